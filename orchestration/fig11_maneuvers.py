"""Seed Fig. 11: 6-DOF manoeuvres of the full ray (straight, turn, dive and surface).

`python orchestration/fig11_maneuvers.py [--out DIR]` = `raybot-fmu maneuvers --stop-time 30`: the straight swim
and the turn on raybot_full, the dive on raybot_dive (raybot_full trimmed near neutral with a ballast payload).
"""

import sys

from raybot_fmu.cli import main

if __name__ == "__main__":
    sys.exit(main(["maneuvers", "--stop-time", "30", *sys.argv[1:]]))
