"""Regenerate docs/validation.md's tables: run the commands the doc shows and rewrite each table in place.

Run:  .venv/bin/python orchestration/validation_tables.py [fig10 fig5 fig11] [--out out/validation]

Each table sits between the lines `<!-- validation_tables.py NAME -->` and `<!-- /validation_tables.py NAME -->`
of the doc. The block written there starts with the exact command that made it and the date, then the table
read from the CSV files that command wrote; so the doc cannot show options other than those that ran. The
plots the command wrote replace the doc's figures (docs/img/).
Without names, all three run: Fig. 10 (6 swims of 30 s), Fig. 5 (10 glides of 24 s), Fig. 11 (3 runs of 30 s),
all monolithic at dt = 2 ms — tens of minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from raybot_fmu.cli import main as raybot_fmu
from raybot_fmu.experiments.glide import LEVEL_PITCH_DEG, regime

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Table:
    """One table of the doc: the raybot-fmu arguments that make it (without --out) and how the CSV files
    that command writes into its --out folder become Markdown."""

    name: str
    command: tuple[str, ...]
    render: Callable[[Path], str]
    figures: tuple[tuple[str, str], ...] = ()  # (file the command writes, its name under docs/img/)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """The columns of a CSV file with a header line, by name."""
    with open(path, newline="") as f:
        header, *rows = list(csv.reader(f))
    values = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: values[:, k] for k, name in enumerate(header)}


def fig10_table(out: Path) -> str:
    """f, tail-tip amplitude A (peak to peak), cruising speed U and St = f A / U of each swim."""
    c = read_csv(out / "tailbeat_sweep.csv")
    lines = ["| f [Hz] | A [m] | U [m/s] | St |", "|---|---|---|---|"]
    lines += [f"| {f:g} | {a:.3f} | {u:.3f} | {st:.2f} |" for f, a, u, st in
              zip(c["frequency_hz"], c["tail_amplitude_m"], c["cruise_speed_m_s"], c["strouhal"])]
    return "\n".join(lines) + "\n\n(A: tail-tip amplitude, peak to peak; U: cruising speed; St = f A / U.)\n"


def power_law(angle_deg: np.ndarray, speed: np.ndarray) -> tuple[float, float, float]:
    """(a, b, rms relative residual) of the least-squares fit log U = log a + b log theta (the seed's Fig. 5C)."""
    b, log_a = np.polyfit(np.log(angle_deg), np.log(speed), 1)
    residual = np.log(speed) - (log_a + b * np.log(angle_deg))
    return float(np.exp(log_a)), float(b), float(np.sqrt(np.mean(residual ** 2)))


def fig5_table(out: Path) -> str:
    """Glide angle, speed along the path, pitch and regime per ballast position; the power law U = a theta^b
    fitted over the steady glides with the disc level (the seed's rays glide level; a steady nose-down dive or a
    nose-up fall is another regime: experiments.glide.regime)."""
    c = read_csv(out / "glide.csv")
    rows = [dict(zip(c, values)) for values in zip(*c.values())]
    regimes = np.array([regime(row) for row in rows])
    lines = ["| x_b [m] | glide angle [deg] | speed [m/s] | pitch (+ nose down) [deg] | regime |",
             "|---|---|---|---|---|"]
    lines += [f"| {r['ballast_x_m']:g} | {r['glide_angle_deg']:.1f} | {r['glide_speed_m_s']:.3f} | "
              f"{r['pitch_deg']:.1f} | {name} |" for r, name in zip(rows, regimes)]
    level = regimes == "glide"
    if level.sum() >= 2:
        a, b, rms = power_law(c["glide_angle_deg"][level], c["glide_speed_m_s"][level])
        lines += ["", f"Power law over the {level.sum()} steady glides with the disc level (|pitch| < "
                      f"{LEVEL_PITCH_DEG:g}°; {c['glide_angle_deg'][level].min():.0f}–"
                      f"{c['glide_angle_deg'][level].max():.0f}°): U = {a:.3f} θ^{b:.3f} (θ in degrees, U in m/s; "
                      f"rms residual {100 * rms:.1f} %)."]
    return "\n".join(lines) + "\n"


def _span(values: np.ndarray, digits: int) -> str:
    """'min … max' (+ 0.0: no '-0.0')."""
    return f"{values.min() + 0.0:.{digits}f} … {values.max() + 0.0:.{digits}f}"


def fig11_table(out: Path) -> str:
    """Per manoeuvre over the run: distance forward (x) and sideways (y), heading change, and the ranges of the
    heading, depth (-z), pitch and roll of the root body."""
    lines = ["| manoeuvre | forward [m] | sideways [m] | heading change [deg] | heading [deg] | depth [m] | "
             "pitch [deg] | roll [deg] |", "|---|---|---|---|---|---|---|---|"]
    for name in ("straight", "turn", "dive"):
        path = out / f"maneuver_{name}.csv"
        if not path.exists():
            continue
        c = read_csv(path)
        lines.append(f"| {name} | {c['x'][-1] - c['x'][0]:.2f} | {c['y'][-1] - c['y'][0]:.3f} | "
                     f"{c['yaw_deg'][-1] - c['yaw_deg'][0]:.1f} | {_span(c['yaw_deg'], 1)} | {_span(-c['z'], 3)} | "
                     f"{_span(c['pitch_deg'], 1)} | {_span(c['roll_deg'], 1)} |")
    return "\n".join(lines) + "\n"


TABLES = {t.name: t for t in (
    Table("fig10", ("sweep", "tailbeat", "raybot_tail", "--freqs", "0.5,1,1.5,2,2.5,3", "--stop-time", "30",
                    "--window", "10"), fig10_table, (("tailbeat_sweep.png", "fig10_tailbeat_sweep.png"),)),
    Table("fig5", ("glide", "raybot_full",
                   "--ballast-x=-0.04,-0.02,0,0.01,0.02,0.03,0.04,0.06,0.07,0.08,0.09,0.1,0.11,0.12",
                   "--stop-time", "24", "--window", "4"), fig5_table, (("glide.png", "fig5_glide.png"),)),
    Table("fig11", ("maneuvers", "--stop-time", "30"), fig11_table,
          tuple((f"maneuver_{n}.png", f"fig11_{n}.png") for n in ("straight", "turn", "dive"))),
)}


def replace_block(text: str, name: str, body: str) -> str:
    """`text` with the lines between its markers of table `name` replaced by `body`; refuses a doc without them."""
    pattern = re.compile(rf"(<!-- validation_tables.py {name} -->\n).*?(<!-- /validation_tables.py {name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"no block '<!-- validation_tables.py {name} -->' ... '<!-- /validation_tables.py {name} -->'")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text, count=1)


def regenerate(doc: Path, tables: list[Table], out: Path) -> None:
    """Run each table's command with --out OUT/<name>, then rewrite its block of `doc` and copy its figures
    into the doc's img/ folder."""
    for table in tables:
        folder = out / table.name
        argv = [*table.command, "--out", str(folder)]
        status = raybot_fmu(argv)
        if status != 0:
            raise SystemExit(f"raybot-fmu {' '.join(argv)}: exit status {status}")
        body = (f"`raybot-fmu {' '.join(argv)}` ({datetime.date.today()}):\n\n" + table.render(folder))
        doc.write_text(replace_block(doc.read_text(), table.name, body))
        for made, shown in table.figures:
            shutil.copyfile(folder / made, doc.parent / "img" / shown)
        print(f"{doc}: rewrote the {table.name} table" + (" and its figures" if table.figures else ""))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"tables to regenerate (default: all of {', '.join(TABLES)})")
    parser.add_argument("--out", type=Path, default=Path("out/validation"), help="folder of the runs' files")
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "validation.md")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(TABLES))
    if unknown:
        parser.error(f"unknown table '{unknown[0]}' (known: {', '.join(TABLES)})")
    regenerate(args.doc, [TABLES[n] for n in args.names or TABLES], args.out)


if __name__ == "__main__":
    main(sys.argv[1:])
