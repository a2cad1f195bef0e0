"""The hydro FMU's force parts <body>.F_<part>[1..3] (buoyancy, added mass, drag, lift, reactive thrust) sum to its
total <body>.F[1..3], in a short swim of raybot_full through its SSP with our master, in both builds."""

from __future__ import annotations

import numpy as np
import pytest

from fmu_common import build, run_child
from raybot_fmu.components import vehicle_file
from raybot_fmu.fmi.build import BUILDS
from raybot_fmu.hydro.fmu import make_component

STOP = 0.5  # s: the tail beats (1.5 Hz), so lift, drag and the reactive thrust are all at work


@pytest.fixture(scope="module")
def swims(tmp_path_factory):
    """(force names, part names by force, {build: {name: series}})."""
    path, spec = vehicle_file("raybot_full")
    outputs = [p.name for p in make_component(path).ports if p.causality == "output"]
    parts = {f"{b.name}.F[{k}]": [n for n in outputs if n.startswith(f"{b.name}.F_") and n.endswith(f"[{k}]")]
             for b in spec.bodies for k in (1, 2, 3)}
    names = [f"hydro.{n}" for n in outputs if n.split(".")[-1].startswith("F")]
    out = {}
    for b in BUILDS:
        _, ssp, _ = build(tmp_path_factory, "raybot_full", build=b)
        run = run_child("series", {"ssp": str(ssp), "stop_time": STOP, "step": spec.solver.time_step, "names": names},
                        tmp_path_factory.mktemp(f"load_parts_{b}"))
        out[b] = {n.removeprefix("hydro."): np.array(run[n]) for n in names}
    return parts, out


@pytest.mark.parametrize("build_name", BUILDS)
def test_force_parts_sum_to_the_total_force_in_a_swim(swims, build_name):
    parts, out = swims
    series = out[build_name]
    for total, names in parts.items():
        assert names, f"{total}: no parts declared"
        summed = sum(series[n] for n in names)
        scale = 1.0 + np.abs(series[total]).max()
        assert np.abs(summed - series[total]).max() <= 1e-12 * scale, total


def test_every_kind_of_part_acts_in_the_swim(swims):
    _, out = swims
    series = out["native"]
    for part in ("buoyancy", "added_mass", "drag", "lift", "reactive"):  # N: each a real load on some body
        largest = max(np.abs(v).max() for n, v in series.items() if f".F_{part}[" in n)
        assert largest > 1e-2, (part, largest)
    assert all(np.array_equal(out["native"][n], out["pythonfmu"][n]) for n in series)  # one compiled step
