"""Reading a vehicle file (TOML, see docs/vehicle-format.md) into a validated VehicleSpec.

`load_vehicle` takes a path to a .toml file or the name of a shipped vehicle; shipped vehicles are
the .toml files in the package folders of SEARCH_PATH. The loader checks the form of every key
(type, shape, required, unknown) with `Table`; `validate_vehicle` then checks the values and
`with_payloads` folds the [[payload]] point masses into their bodies. A file with `base = "..."` is a
derived vehicle: its document is merged onto its base's (DERIVED_KEYS) before any of this.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import VehicleFileError
from ..actuator.params import parse_actuator
from ..controller.params import parse_controller
from ..hydro.params import parse_body_hydro, parse_environment
from ..spatial import IDENTITY_QUAT, quat_from_euler
from ..tables import Table, did_you_mean
from ..spec import WORLD, BodySpec, InitialSpec, JointSpec, PayloadSpec, Shape, SolverSpec, VehicleSpec
from .validate import (TOP, WORLD_INITIAL, body_section, check_shape, joint_section, payload_section,
                       validate_vehicle, with_payloads)

# (package, folder) pairs searched, in order, for shipped vehicles "<name>.toml"
SEARCH_PATH: tuple[tuple[str, str], ...] = (("raybot_fmu.vehicle", "examples"), ("raybot_fmu", "vehicles"))

# ---- Sections owned by other subsystems: THE one place where they are dispatched ---------------
# Each entry maps a key to a parser; the object it returns is stored in the spec field of the same
# name (VehicleSpec.environment / .actuator / .controller, BodySpec.hydro). The loader calls
# `table.finish()` after the parser, so unknown keys inside a section are refused too. Vehicle-level
# parsers get (table, bodies, joints): the actuator and controller refer to bodies and joints.
VEHICLE_SECTIONS: dict[str, Callable[..., Any]] = {
    "environment": lambda table, bodies, joints: parse_environment(table),
    "actuator": parse_actuator,
    "controller": lambda table, bodies, joints: parse_controller(table, joints),
}
BODY_SECTIONS: dict[str, Callable[..., Any]] = {"hydro": parse_body_hydro}  # [body.hydro]


def _sections(parent: Table, parsers: dict[str, Callable[..., Any]], prefix: str, *context) -> dict[str, Any]:
    """Run the registered parser of each extension section present in `parent`."""
    parsed = {}
    for key, parse in parsers.items():
        if parent.has(key):
            table = Table(parent.get_raw(key), parent.source, prefix + key)
            parsed[key] = parse(table, *context)
            table.finish()
    return parsed


def _shipped() -> dict[str, Any]:
    """Shipped vehicle name -> resource, the first folder of SEARCH_PATH winning."""
    found: dict[str, Any] = {}
    for package, folder in SEARCH_PATH:
        directory = resources.files(package).joinpath(folder)
        if directory.is_dir():
            for item in sorted(directory.iterdir(), key=lambda r: r.name):
                if item.name.endswith(".toml"):
                    found.setdefault(item.name[: -len(".toml")], item)
    return found


def vehicle_names() -> list[str]:
    """Names of the shipped vehicles, loadable with load_vehicle(name)."""
    return sorted(_shipped())


def load_vehicle(name_or_path: str | os.PathLike) -> VehicleSpec:
    """Load, check and complete a vehicle: a shipped name ("pendulum") or a path to a .toml file."""
    return _spec(*_document(name_or_path, ()))


def as_spec(vehicle: "VehicleSpec | str | os.PathLike") -> VehicleSpec:
    """A VehicleSpec as it is; a shipped name or a path loaded with load_vehicle."""
    return vehicle if isinstance(vehicle, VehicleSpec) else load_vehicle(vehicle)


def vehicle_sources(name_or_path: str | os.PathLike) -> list[tuple[str, str, bool]]:
    """(source, text, shipped) of a vehicle file and of each base it derives from, in reading order: all the
    content a vehicle depends on (an FMU build hashes it). The files are read and merged (a base is checked
    as a vehicle), the file itself is not: the FMI layer also builds FMUs of files that are not vehicles."""
    read: list[tuple[str, str, bool]] = []
    _document(name_or_path, (), read=read)
    return read


def _locate(name_or_path: str | os.PathLike, relative_to: Path | None = None) -> tuple[Any, str, str]:
    """(resource, source, stem) of a shipped name or a path (a relative path from `relative_to`)."""
    shipped = _shipped()
    if isinstance(name_or_path, str) and name_or_path in shipped:
        return shipped[name_or_path], str(shipped[name_or_path]), name_or_path
    path = Path(name_or_path)
    if relative_to is not None and not path.is_absolute():
        path = relative_to / path
    return path, str(path), path.stem


def _document(name_or_path: str | os.PathLike, chain: tuple[str, ...],
              relative_to: Path | None = None, read: list | None = None) -> tuple[dict, str, str]:
    """The TOML document of a vehicle file as (data, source, stem), a derived file merged onto its base
    (`chain`: the sources of the derived files that lead here, to refuse a cycle; `read` collects
    (source, text, shipped) of every file read)."""
    resource, source, stem = _locate(name_or_path, relative_to)
    try:
        text = resource.read_text(encoding="utf-8")
    except FileNotFoundError:
        message = "no such file" if Path(source).suffix else (
            f"neither a file nor a shipped vehicle{did_you_mean(str(name_or_path), vehicle_names())}; "
            f"shipped vehicles are: {', '.join(vehicle_names())}")
        raise VehicleFileError(source, "file", None, message) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise VehicleFileError(source, "file", None, f"cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleFileError(source, "file", None, f"TOML syntax error: {exc}") from None
    if read is not None:
        read.append((source, text, isinstance(name_or_path, str) and name_or_path in _shipped()))
    if "base" in data:
        data = _derive(data, source, chain, read)
    return data, source, stem


def _spec(data: dict, source: str, stem: str) -> VehicleSpec:
    spec, payloads = _vehicle(data, source, stem)
    return with_payloads(spec, payloads)


# ---- Derived vehicle files: base = "<shipped name or path>" -------------------------------------
# What a derived file may set; everything else (bodies, joints, hydro, actuator, solver, gravity, ...)
# is its base's. [initial] and [controller] merge key by key (sub-tables recursively), payloads add up.
DERIVED_KEYS = ("base", "vehicle", "initial", "controller", "payload")
DERIVED_VEHICLE_KEYS = ("name", "description")  # not inherited: they default as in any file
ORIENTATION_KEYS = ("orientation", "euler_deg")  # alternatives: setting one replaces both


def _derive(data: dict, source: str, chain: tuple[str, ...], read: list | None = None) -> dict:
    """The document of the derived file `data` merged onto its base's (the base loaded and checked first)."""
    top = Table(data, source, TOP)
    base = top.get_str("base")
    allowed = ", ".join(DERIVED_KEYS)
    for key in data:
        if key not in DERIVED_KEYS:
            raise top.error(key, f"a derived vehicle (base = '{base}') takes its {key} from the base; "
                                 f"it may set only: {allowed}")
    head = Table(data.get("vehicle", {}), source, "vehicle")
    for key in head.data:
        if key not in DERIVED_VEHICLE_KEYS:
            raise head.error(key, f"a derived vehicle (base = '{base}') takes this key from the base; "
                                  f"it may set only: {', '.join(DERIVED_VEHICLE_KEYS)}")
    chain += (str(Path(source).resolve()),)
    resource, base_source, _ = _locate(base, Path(source).parent)
    if not resource.is_file():
        raise top.error("base", f"'{base}' is neither a shipped vehicle ({', '.join(vehicle_names())}) "
                                f"nor a file ({base_source})")
    if str(Path(base_source).resolve()) in chain:
        raise top.error("base", f"the base files form a cycle: {' -> '.join([*chain, str(Path(base_source).resolve())])}")
    base_data, base_source, base_stem = _document(base, chain, Path(source).parent, read)
    _spec(base_data, base_source, base_stem)  # the base must be a valid vehicle on its own
    merged = {k: v for k, v in base_data.items() if k != "payload"}
    merged["vehicle"] = {k: v for k, v in base_data.get("vehicle", {}).items() if k not in DERIVED_VEHICLE_KEYS}
    merged["vehicle"].update(head.data)
    for key in ("initial", "controller"):
        if key in data:
            override = Table(data[key], source, key).data
            if key == "initial" and any(k in override for k in ORIENTATION_KEYS):
                merged[key] = {k: v for k, v in base_data.get(key, {}).items() if k not in ORIENTATION_KEYS}
            merged[key] = _merge(merged.get(key, {}), override)
    payloads = top.get_raw("payload", [])
    if not isinstance(payloads, list):
        raise top.error("payload", "must be an array of tables, written [[payload]]")
    merged["payload"] = base_data.get("payload", []) + payloads
    return merged


def _merge(base: dict, override: dict) -> dict:
    """`base` with the keys of `override` replaced; tables present in both merge recursively."""
    merged = dict(base)
    for key, value in override.items():
        both_tables = isinstance(value, dict) and isinstance(base.get(key), dict)
        merged[key] = _merge(base[key], value) if both_tables else value
    return merged


def _vehicle(data: dict, source: str, stem: str) -> tuple[VehicleSpec, tuple[PayloadSpec, ...]]:
    """The VehicleSpec and payloads a parsed TOML document declares (forms checked here, values by validate)."""
    top = Table(data, source, TOP)
    head = Table(top.get_raw("vehicle", {}), source, "vehicle")
    name = head.get_str("name", stem)
    description = head.get_str("description", "")
    gravity = head.get_float("gravity", 9.81)
    root = head.get_str("root") if head.has("root") else None
    head.finish()

    bodies = tuple(_body(t) for t in _table_list(top, "body"))
    joints = tuple(_joint(t) for t in _table_list(top, "joint"))
    initial = _initial(Table(top.get_raw("initial", {}), source, "initial"))
    solver = _solver(Table(top.get_raw("solver", {}), source, "solver"))
    if top.has("initial") and any(j.parent == WORLD for j in joints):
        raise VehicleFileError(source, "initial", None, WORLD_INITIAL)
    spec = VehicleSpec(name=name, description=description, gravity=gravity, root=root, bodies=bodies,
                       joints=joints, initial=initial, solver=solver, source=source)
    validate_vehicle(spec)  # bodies and joints checked before the sections that refer to them are parsed
    extensions = _sections(top, VEHICLE_SECTIONS, "", bodies, joints)
    payloads = tuple(_payload(t) for t in _table_list(top, "payload"))
    top.finish()
    return replace(spec, **extensions), payloads


def _table_list(top: Table, key: str) -> list[Table]:
    """The array of tables [[key]], each labelled "key #n" until its name is read."""
    items = top.get_raw(key, [])
    if not isinstance(items, list):
        raise top.error(key, f"must be an array of tables, written [[{key}]]")
    return [Table(item, top.source, f"{key} #{i + 1}") for i, item in enumerate(items)]


def _orientation(t: Table) -> np.ndarray:
    """`orientation` (quaternion w, x, y, z) or `euler_deg` (roll, pitch, yaw; zyx, degrees)."""
    if t.has("orientation") and t.has("euler_deg"):
        raise t.error("euler_deg", "give either orientation or euler_deg, not both")
    if t.has("euler_deg"):
        roll, pitch, yaw = np.radians(t.get_array("euler_deg", (3,)))
        return quat_from_euler(roll, pitch, yaw)
    return t.get_array("orientation", (4,), IDENTITY_QUAT)


def _shape(t: Table) -> Shape:
    kind = t.get_str("kind")
    shape = Shape(kind, t.get_raw("dimensions"), tuple(t.get_array("center", (3,), np.zeros(3))))
    t.finish()
    return shape


def _body(t: Table) -> BodySpec:
    name = t.get_str("name")
    t.section = body_section(name)
    shape_table = t.sub("shape")
    shape = None
    if shape_table is not None:
        shape = check_shape(_shape(shape_table), t.section, t.source)  # before its volume is used as the default
    default_volume = 0.0 if shape is None else shape.volume()
    cb = t.get_array("center_of_buoyancy", (3,)) if t.has("center_of_buoyancy") else None
    body = BodySpec(name=name, mass=t.get_float("mass"), inertia=t.get_raw("inertia"),
                    center_of_gravity=t.get_array("center_of_gravity", (3,), np.zeros(3)),
                    center_of_buoyancy=cb, volume=t.get_float("volume", default_volume), shape=shape,
                    position=t.get_array("position", (3,), np.zeros(3)), orientation=_orientation(t),
                    added_mass=t.get_raw("added_mass", None), **_sections(t, BODY_SECTIONS, t.section + "."))
    t.finish()
    return body


def _joint(t: Table) -> JointSpec:
    name = t.get_str("name")
    t.section = joint_section(name)
    optional = {key: t.get_array(key, (3,)) for key in ("axis", "second_axis") if t.has(key)}
    joint = JointSpec(name=name, kind=t.get_str("kind"), parent=t.get_str("parent"),
                      child=t.get_str("child"), parent_anchor=t.get_array("parent_anchor", (3,)),
                      child_anchor=t.get_array("child_anchor", (3,)),
                      stiffness=t.get_raw("stiffness", ()), damping=t.get_raw("damping", ()),
                      initial=t.get_raw("initial", ()), initial_rate=t.get_raw("initial_rate", ()),
                      limits=t.get_array("limits", (2,)) if t.has("limits") else None, **optional)
    t.finish()
    return joint


def _payload(t: Table) -> PayloadSpec:
    name = t.get_str("name")
    t.section = payload_section(name)
    payload = PayloadSpec(name=name, mass=t.get_float("mass"), position=t.get_array("position", (3,)),
                          body=t.get_str("body") if t.has("body") else None)
    t.finish()
    return payload


def _initial(t: Table) -> InitialSpec:
    initial = InitialSpec(position=t.get_array("position", (3,), np.zeros(3)), orientation=_orientation(t),
                          velocity=t.get_array("velocity", (3,), np.zeros(3)),
                          angular_velocity=t.get_array("angular_velocity", (3,), np.zeros(3)))
    t.finish()
    return initial


def _solver(t: Table) -> SolverSpec:
    d = SolverSpec()
    solver = SolverSpec(method=t.get_str("method", d.method),
                        position_tolerance=t.get_float("position_tolerance", d.position_tolerance),
                        velocity_tolerance=t.get_float("velocity_tolerance", d.velocity_tolerance),
                        max_iterations=t.get_int("max_iterations", d.max_iterations),
                        time_step=t.get_float("time_step", d.time_step))
    t.finish()
    return solver
