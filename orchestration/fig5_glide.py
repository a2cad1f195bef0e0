"""Seed Fig. 5: passive glides of the ballasted full ray over a range of trims.

`python orchestration/fig5_glide.py [--out DIR]` = `raybot-fmu glide --vehicle raybot_full ...` with a finer
ballast grid (24 s glides, the last 4 s averaged), from ballast behind the centre (steeper glides) to past the
last steady trim (~4 cm forward; ~9 cm before the Munk moment was counted once).
"""

import sys

from raybot_fmu.cli import main

if __name__ == "__main__":
    grid = "-0.04,-0.02,0,0.01,0.02,0.03,0.04,0.06,0.07,0.08,0.09,0.1,0.11,0.12"
    sys.exit(main(["glide", "--vehicle", "raybot_full", f"--ballast-x={grid}", *sys.argv[1:]]))
