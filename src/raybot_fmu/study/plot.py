"""`raybot-fmu plot STUDY --x KEY --y METRIC [--hue KEY]`: a metric against an input, from a study's table.

STUDY is a study's Parquet table or the folder holding its study.parquet (with the part files of a study that
was interrupted: their rows too). The runs with status ok are
drawn, sorted by x, one line per value of the hue key; writes DIR/plot_<y>_vs_<x>[_by_<hue>].png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cli_options import out
from ..errors import RaybotError
from ..tables import did_you_mean
from .command import TABLE
from .table import columns, has_table, read_table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", type=Path, help="a study's table (.parquet) or its folder")
    parser.add_argument("--x", required=True, help="the input (or column) on the horizontal axis")
    parser.add_argument("--y", required=True, help="the metric (or column) on the vertical axis")
    parser.add_argument("--hue", default=None, help="a column: one line per value")
    out(parser, "plot_<y>_vs_<x>[_by_<hue>].png")


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)


def plot_study(rows: list[dict], x: str, y: str, hue: str | None, path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict = {}
    for row in rows:
        groups.setdefault(row[hue] if hue else None, []).append(row)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for value, group in sorted(groups.items(), key=lambda item: str(item[0])):
        group = sorted(group, key=lambda r: r[x])
        ax.plot([r[x] for r in group], [r[y] for r in group], "o-", label=None if hue is None else f"{hue} = {value}")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(title)
    if hue is not None:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args) -> int:
    table = args.study / TABLE if args.study.is_dir() else args.study
    if not has_table(table):
        raise RaybotError(f"{table}: no such study table")
    rows = read_table(table)
    known = columns(rows)
    for option, name in (("--x", args.x), ("--y", args.y), ("--hue", args.hue)):
        if name is not None and name not in known:
            raise RaybotError(f"{option} '{name}': not a column of {table}{did_you_mean(name, known)}")
    ok = [r for r in rows if r.get("status") == "ok"]
    if not ok:
        raise RaybotError(f"{table}: no run with status ok to plot")
    name = f"plot_{_safe(args.y)}_vs_{_safe(args.x)}" + (f"_by_{_safe(args.hue)}" if args.hue else "") + ".png"
    title = f"{ok[0].get('vehicle', table.stem)}: {len(ok)} runs"
    path = plot_study(ok, args.x, args.y, args.hue, args.out / name, title)
    print(f"wrote {path} ({len(ok)} of {len(rows)} runs: those with status ok)")
    return 0
