"""CasADi-designed controllers: the controller contract, the averaged model, LQR and MPC designs,
and CasadiController.fmu (docs/control.md).

`design(kind, vehicle) -> casadi.Function` builds the shipped design "lqr" or "mpc" for a vehicle from
its committed averaged model (control/data/<vehicle>.json); `write_design(kind, vehicle, out)` saves it
as a .casadi file (what `raybot-fmu design` and `raybot-fmu build --controller` use).
"""

from __future__ import annotations

from pathlib import Path

from .contract import Contract, ContractError, controller_contract, load_function

DESIGNS = ("lqr", "mpc")


def design(kind: str, vehicle: str | Path):
    """The shipped CasADi design `kind` for a vehicle (a shipped name or a .toml), checked against its contract."""
    from ..components import vehicle_file
    from . import designs as d
    from .contract import function_problems
    from .reduced import load_model
    if kind not in DESIGNS:
        raise ValueError(f"unknown design '{kind}' (known: {', '.join(DESIGNS)})")
    path, spec = vehicle_file(vehicle)
    contract = controller_contract(path)
    if spec.actuator is None:
        raise ContractError(f"vehicle '{spec.name}'", ["the designs drive a servo tail; it has no [actuator]"])
    travel = min(spec.actuator.servo.travel, spec.controller.command_limit)
    build = d.lqr_controller if kind == "lqr" else d.mpc_controller
    depth = spec.controller.depth
    if depth.enabled and depth.output != "angle":
        raise ContractError(f"vehicle '{spec.name}'", ["the designs command the depth-loop joints' rest angles "
                                                       f"([controller.depth] output = \"angle\"), not '{depth.output}'"])
    bend = d.BendServo(depth.signs, depth.fin_limit) if depth.enabled else None
    function = build(contract, load_model(spec.name), travel, spec.actuator.servo.no_load_speed, bend=bend)
    problems = function_problems(function, contract)
    if problems:  # the designs are built from the contract: this is a bug, not a user error
        raise RuntimeError(f"design '{kind}' for {spec.name} breaks the contract: {problems}")
    return function


def write_design(kind: str, vehicle: str | Path, out: Path) -> Path:
    """Save `design(kind, vehicle)` to `out` (.casadi)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    design(kind, vehicle).save(str(out))
    return out


__all__ = ["DESIGNS", "Contract", "ContractError", "controller_contract", "design", "load_function", "write_design"]
