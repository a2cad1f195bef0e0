"""The trace cache (compiled.Recipe, compiled.loaded): a recorded step is loaded without tracing and evaluates
bitwise as its fresh trace; the key changes with each kind of input of a trace (a traced constant, a
structural choice, an iteration limit, the traced function, a source file, a library version), so no
library of another trace is ever loaded; what has no content digest is refused, not keyed by its repr."""

from __future__ import annotations

import shutil
import sys
from dataclasses import replace
from pathlib import Path

import casadi
import numpy as np
import pytest

import raybot_fmu
from raybot_fmu import compiled
from raybot_fmu.compiled import Recipe, content_key, loaded, source_digest
from raybot_fmu.errors import RaybotError
from raybot_fmu.fmi.native import build_native_fmu
from raybot_fmu.multibody import fmu as dynamics_fmu
from raybot_fmu.multibody.engine import step_function
from raybot_fmu.multibody.model import compile_model, constant_pattern, constants, initial_state
from raybot_fmu.vehicle import load_vehicle

SPEC = load_vehicle("pendulum")
MODEL = compile_model(SPEC)
calls = []


def counted_step_function(model):
    """engine.step_function, counting its traces."""
    calls.append(model)
    return step_function(model)


def inputs(model, spec=SPEC):
    """(x, u, c, h) of the model's step at its initial state, moving, with nonzero wrenches and efforts."""
    state, N = initial_state(model, spec), model.n_bodies
    x = np.zeros(step_function(model).numel_in(0))
    x[:3 * N], x[3 * N:7 * N], x[7 * N:13 * N] = state.r.ravel(), state.q.ravel(), state.nu.ravel() + 0.1
    u = np.full(6 * N + model.coords.size, 0.3)
    return [x, u, constants(model)[constant_pattern(model)], np.array([1e-3])]


def evaluated(function, args):
    out = [np.asarray(o).ravel() for o in function(*args)]
    assert all(np.isfinite(o).all() for o in out)
    return out


def with_body(spec, **changes):
    """The spec with its first body's fields changed."""
    return replace(spec, bodies=(replace(spec.bodies[0], **changes), *spec.bodies[1:]))


def test_a_recorded_recipe_is_loaded_without_tracing_and_equals_its_trace_bitwise(tmp_path):
    calls.clear()
    recipe = Recipe(counted_step_function, (MODEL,))
    first = loaded(recipe, tmp_path)
    assert len(calls) == 1 and (tmp_path / "traced" / f"{recipe.key}.json").is_file()
    again = loaded(Recipe(counted_step_function, (compile_model(load_vehicle("pendulum")),)), tmp_path)
    assert len(calls) == 1  # an equal model (another instance) found the record: no trace
    args = inputs(MODEL)
    for got, want in zip(evaluated(again, args), evaluated(step_function(MODEL), args)):
        assert np.array_equal(got, want)
    assert first.name() == again.name()


def test_a_record_whose_library_is_gone_is_traced_again(tmp_path):
    calls.clear()
    loaded(Recipe(counted_step_function, (MODEL,)), tmp_path)
    for so in (tmp_path / "compiled").glob("*.so"):
        so.unlink()
    loaded(Recipe(counted_step_function, (MODEL,)), tmp_path)
    assert len(calls) == 2 and list((tmp_path / "compiled").glob("*.so"))


def test_a_changed_structural_constant_misses_the_cache_and_loads_its_own_step(tmp_path):
    # the hinge's anchor on the body is folded into the traced code (not an input c of the step)
    joint = SPEC.joints[0]
    moved_spec = replace(SPEC, joints=(replace(joint, child_anchor=joint.child_anchor + 0.01), *SPEC.joints[1:]))
    moved = compile_model(moved_spec)
    calls.clear()
    first = loaded(Recipe(counted_step_function, (MODEL,)), tmp_path)
    got = loaded(Recipe(counted_step_function, (moved,)), tmp_path)
    assert len(calls) == 2 and got.name() != first.name()
    args = inputs(moved, moved_spec)
    assert all(np.array_equal(g, w) for g, w in zip(evaluated(got, args), evaluated(step_function(moved), args)))


def key(fn=step_function, *args):
    return Recipe(fn, args or (MODEL,)).key


def test_the_key_changes_with_each_kind_of_input_of_the_trace(monkeypatch):
    base = key()
    assert key() == key(step_function, compile_model(load_vehicle("pendulum")))  # content, not identity
    joint = SPEC.joints[0]
    changed = {
        "a traced number, by one ulp": compile_model(with_body(SPEC, mass=float(np.nextafter(SPEC.bodies[0].mass,
                                                                                              np.inf)))),
        "a structural constant": compile_model(replace(SPEC, joints=(replace(joint, axis=np.array([0.0, 0.0, 1.0])),))),
        "an iteration limit": compile_model(replace(SPEC, solver=replace(SPEC.solver,
                                                                          max_iterations=SPEC.solver.max_iterations + 1))),
        "the solver": compile_model(replace(SPEC, solver=replace(SPEC.solver, method="sequential"))),
    }
    keys = {why: key(step_function, model) for why, model in changed.items()}
    keys["the traced function"] = key(counted_step_function)
    keys["another argument"] = key(step_function, MODEL, 1)
    monkeypatch.setattr(compiled, "source_digest", lambda: "edited")  # what any edited source file gives (below)
    keys["a source file"] = key()
    monkeypatch.undo()
    for module, name in ((casadi, "__version__"), (np, "__version__"), (sys, "version")):
        monkeypatch.setattr(module, name, getattr(module, name) + ".1")
        keys[f"{module.__name__}'s version"] = key()
        monkeypatch.undo()
    assert key() == base
    assert len(set(keys.values()) | {base}) == len(keys) + 1, keys


def test_a_one_byte_edit_of_any_traced_or_shipped_c_source_file_changes_the_source_digest(tmp_path):
    package = Path(raybot_fmu.__file__).parent
    copy = tmp_path / "raybot_fmu"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    digest = source_digest.__wrapped__  # not the per-process memo: the files change under it here
    assert digest(copy) == source_digest()
    seen = {source_digest()}
    for name in ("multibody/kernels.py", "linalg.py", "spatial.py", "compiled.py", "hydro/loads.py",
                 "fmi/native/fmi2_runtime.c", "fmi/native/cosim_loop.c"):
        f = copy / name
        text = f.read_text()
        f.write_text(text.replace("1", "2", 1))
        seen.add(digest(copy))
        f.write_text(text)
    assert len(seen) == 8 and digest(copy) == source_digest()


def test_content_without_a_digest_is_refused_not_keyed_by_its_repr():
    for value in (object(), {1, 2}, lambda: 0, casadi.SX.sym("x")):
        with pytest.raises(TypeError, match="no content digest"):
            content_key(value)
    assert content_key(np.array([1.5, "a"], dtype=object)) == content_key(np.array([1.5, "a"], dtype=object))


def test_the_dynamics_component_configures_from_the_cache_without_tracing(tmp_path, monkeypatch):
    monkeypatch.setenv("RAYBOT_FMU_CACHE", str(tmp_path))
    vehicle = Path(raybot_fmu.__file__).parent / "vehicle" / "examples" / "pendulum.toml"
    first = dynamics_fmu.make_component(vehicle)
    first.configure({p.name: p.start for p in first.ports if p.causality == "parameter"})

    def no_trace(model):
        raise AssertionError("traced although the cache holds the step")
    monkeypatch.setattr(dynamics_fmu, "step_function", no_trace)
    second = dynamics_fmu.make_component(vehicle)
    start = {p.name: p.start for p in second.ports if p.causality == "parameter"}
    second.configure(start)
    u = np.linspace(-1.0, 1.0, sum(p.causality == "input" for p in second.ports))
    assert np.array_equal(second.step(0.0, 1e-3, u), first.step(0.0, 1e-3, u))
    with pytest.raises(RaybotError, match="mass"):  # a refusal names its rule from the record
        second.configure({**start, f"{MODEL.body_names[0]}.mass": -1.0})


def test_a_native_fmu_built_before_is_found_by_its_recipe_without_tracing(tmp_path, monkeypatch):
    monkeypatch.setenv("RAYBOT_FMU_CACHE", str(tmp_path / "cache"))
    vehicle = Path(raybot_fmu.__file__).parent / "vehicle" / "examples" / "pendulum.toml"
    lines = []
    first = build_native_fmu(dynamics_fmu.make_component(vehicle), "RigidBodyDynamics", tmp_path / "a", "pendulum",
                             echo=lines.append)

    def no_trace(model):
        raise AssertionError("traced although the cache holds the FMU")
    monkeypatch.setattr(dynamics_fmu, "step_function", no_trace)
    again = build_native_fmu(dynamics_fmu.make_component(vehicle), "RigidBodyDynamics", tmp_path / "b", "pendulum",
                             echo=lines.append)
    assert again.read_bytes() == first.read_bytes() and lines[1].startswith("RigidBodyDynamics.fmu: from the cache")
    with pytest.raises(AssertionError, match="traced although"):  # other content (here the description) is no hit
        build_native_fmu(dynamics_fmu.make_component(vehicle), "RigidBodyDynamics", tmp_path / "c", "another text",
                         echo=lines.append)


def test_one_vehicle_file_read_from_two_folders_has_one_key_and_one_step_name(tmp_path):
    # a pythonfmu FMU reads its vehicle file from wherever the host unpacked it: that path is not content
    text = (Path(raybot_fmu.__file__).parent / "vehicle" / "examples" / "pendulum.toml").read_text()
    specs = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "pendulum.toml").write_text(text)
        specs.append(load_vehicle(tmp_path / folder / "pendulum.toml"))
    models = [compile_model(s) for s in specs]
    assert specs[0].source != specs[1].source and models[0].source != models[1].source  # kept for messages
    assert key(step_function, models[0]) == key(step_function, models[1])
    assert step_function(models[0]).name() == step_function(models[1]).name()  # the same C, one library
