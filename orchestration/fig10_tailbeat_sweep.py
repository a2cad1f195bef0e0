"""Seed Fig. 10 with the paper's frequency grid: `python orchestration/fig10_tailbeat_sweep.py [--out DIR]`.

The same as `raybot-fmu sweep tailbeat raybot_tail --freqs 0.5,1,1.5,2,2.5,3 --stop-time 30 --window 10 --out DIR`:
30 s swims, averaged over the last 10 s, so that every point reaches its cruising speed.
"""

import sys

from raybot_fmu.cli import main

if __name__ == "__main__":
    sys.exit(main(["sweep", "tailbeat", "raybot_tail", "--freqs", "0.5,1,1.5,2,2.5,3",
                   "--stop-time", "30", "--window", "10", *sys.argv[1:]]))
