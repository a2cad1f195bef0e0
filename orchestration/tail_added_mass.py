"""The tails' lateral added mass from the 3-D potential flow of the tail's planform (docs/raybot.md §3).

The tail (tail1, then tail2's stem and caudal fin) is one flat plate in its x-z plane; each segment's sway,
roll and yaw added mass is the plate's (hydro/plate_added_mass.py) with that segment moving and the other held
still (the seed's bodies are hydrodynamically independent, so the coupling between segments is left out; it is
printed). Strip theory, the previous shipped value, is printed beside it. `--write` puts the 3-D values into the
lateral entries of the shipped vehicle files' `added_mass` (the other entries, the seed estimate, unchanged).
`--blend 0.5,1 --blend-dir DIR` writes copies of raybot_tail.toml whose tails' lateral entries are
M_3D + b (M_strip - M_3D) (the roll entry stays the 3-D one): the sensitivity of docs/validation.md.

    .venv/bin/python orchestration/tail_added_mass.py [--write] [--blend B,... --blend-dir DIR]
"""

from __future__ import annotations

import argparse
import re
import tomllib
from pathlib import Path

import numpy as np

from raybot_fmu.hydro.plate_added_mass import lateral_added_mass, plate_added_mass, trapezoid

RHO = 1000.0
VEHICLES = Path(__file__).resolve().parents[1] / "src" / "raybot_fmu" / "vehicles"
LATERAL = (1, 3, 5)
# in tail1's frame (origin at the tail-root hinge, x aft negative); section heights of docs/raybot.md §1
TAIL1 = trapezoid(-0.15, 0.0, (-0.02, 0.02), (-0.025, 0.025), panels_along=2.0)        # 0.04 -> 0.05 m on the axis
STEM = trapezoid(-0.22, -0.15, (-0.015, 0.015), (-0.02, 0.02), panels_along=1.5)      # 0.03 -> 0.04 m on the axis
FIN = trapezoid(-0.30, -0.22, (-0.09, 0.06), (-0.045, 0.015), panels_along=1.0)       # 0.15 -> 0.06 m, centre -0.015
SEGMENTS = {"tail1": ((-0.15, 0.0), 0.0), "tail2": ((-0.30, -0.15), -0.15)}         # x range, hinge x


def strip_lateral(pieces, moving, origin_x, n=4000):
    """Strip theory's lateral block: m(x) = pi/4 rho h^2, M_22 = int m, M_26 = int m x, M_66 = int m x^2, M_24 = -int m z_c."""
    out = np.zeros((6, 6))
    for p in pieces:
        x = p.x0 + (p.x1 - p.x0) * (np.arange(n) + 0.5) / n
        keep = (x >= moving[0]) & (x <= moving[1])
        lo, hi = p.lower(x[keep]), p.upper(x[keep])
        m, zc, arm = np.pi / 4 * RHO * (hi - lo) ** 2 * (p.x1 - p.x0) / n, 0.5 * (lo + hi), x[keep] - origin_x
        block = np.array([[m.sum(), -(m * zc).sum(), (m * arm).sum()],
                          [-(m * zc).sum(), (m * zc ** 2).sum(), -(m * arm * zc).sum()],
                          [(m * arm).sum(), -(m * arm * zc).sum(), (m * arm ** 2).sum()]])
        out[np.ix_(LATERAL, LATERAL)] += block
    return out


def segment_added_mass(name):
    """(3-D with the other segment still, 3-D of the segment alone, strip theory) lateral M_A (6, 6) of a segment."""
    moving, hinge = SEGMENTS[name]
    own = [TAIL1] if name == "tail1" else [STEM, FIN]
    return (lateral_added_mass([TAIL1, STEM, FIN], moving, RHO, hinge),
            lateral_added_mass(own, moving, RHO, hinge), strip_lateral(own, moving, hinge))


def coupling():
    """Sway-sway coupling M_12 [kg] between the two segments' lateral motions (left out of the per-body model)."""
    def on(rng):
        return lambda x, z: np.where((x >= rng[0]) & (x <= rng[1]), 1.0, 0.0)
    m = plate_added_mass([TAIL1, STEM, FIN], [on(SEGMENTS["tail1"][0]), on(SEGMENTS["tail2"][0])], RHO)
    return m[0, 1]


def _row(values):
    return "[" + ", ".join(f"{v:.6g}" if v else "0" for v in values) + "]"


def blended(shipped, strip, b):
    """M_3D + b (M_strip - M_3D) in the entries strip theory models (sway, yaw and their couplings; not roll)."""
    out = shipped + b * (strip - shipped)
    out[3, 3] = shipped[3, 3]
    return out


def write(file: Path, name: str, lateral: np.ndarray) -> None:
    """Replace the lateral entries of body `name`'s added_mass in `file`, keeping its other entries and layout."""
    text = file.read_text()
    shipped = np.array([b for b in tomllib.loads(text)["body"] if b["name"] == name][0]["added_mass"], dtype=float)
    idx = np.ix_(LATERAL, LATERAL)
    shipped[idx] = np.where(np.abs(lateral[idx]) > 1e-9, lateral[idx], 0.0)  # grid noise of a symmetric entry
    line = ("added_mass = [" + ", ".join(_row(r) for r in shipped) + "]   # 3-D potential flow of the tail's plate "
            "laterally (orchestration/tail_added_mass.py), the seed estimate otherwise (docs/raybot.md §3)")
    start = text.index(f'name = "{name}"')
    new, count = re.subn(r"^added_mass = \[.*$", line, text[start:], count=1, flags=re.M)
    assert count == 1, f"{file.name}: no added_mass line after body {name}"
    file.write_text(text[:start] + new)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="write the 3-D values into the shipped vehicle files")
    parser.add_argument("--blend", default="", help="comma-separated b: M_3D + b (M_strip - M_3D) (with --blend-dir)")
    parser.add_argument("--blend-dir", type=Path, help="folder for the raybot_tail_strip<b>.toml copies")
    args = parser.parse_args()
    names = ("sway [kg]", "sway-roll [kg m]", "sway-yaw [kg m]", "roll [kg m^2]", "roll-yaw [kg m^2]", "yaw [kg m^2]")
    entries = ((1, 1), (1, 3), (1, 5), (3, 3), (3, 5), (5, 5))
    results = {name: segment_added_mass(name) for name in SEGMENTS}
    print("| body | entry | 3-D, other segment still (shipped) | 3-D, segment alone | strip theory | 3-D / strip |")
    print("|---|---|---|---|---|---|")
    for name, (shipped, alone, strip) in results.items():
        for label, (i, j) in zip(names, entries):
            ratio = f"{shipped[i, j] / strip[i, j]:.2f}" if abs(strip[i, j]) > 1e-9 else "-"
            print(f"| {name} | {label} | {shipped[i, j]:.4g} | {alone[i, j]:.4g} | {strip[i, j]:.4g} | {ratio} |")
    print(f"sway coupling tail1-tail2 (left out): {coupling():.4g} kg")
    if args.write:
        for file in ("raybot_tail.toml", "raybot_full.toml"):
            for name, (shipped, _, _) in results.items():
                write(VEHICLES / file, name, shipped)
        print("wrote the lateral entries of tail1 and tail2 into raybot_tail.toml and raybot_full.toml")
    for b in (float(x) for x in args.blend.split(",") if x):
        args.blend_dir.mkdir(parents=True, exist_ok=True)
        copy = args.blend_dir / f"raybot_tail_strip{b:g}.toml"
        copy.write_text((VEHICLES / "raybot_tail.toml").read_text())
        for name, (shipped, _, strip) in results.items():
            write(copy, name, blended(shipped, strip, b))
        print(f"wrote {copy}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
