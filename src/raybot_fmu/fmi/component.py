"""The protocol a physics core implements to become an FMU, and how an FMU names its core.

A thin per-component class (one per FMU: dynamics, hydro, actuator, controller) adapts a pure
physics core to `Component`; `adapter.ComponentSlave` turns any `Component` into an FMI 2.0
co-simulation slave. The adapter owns everything FMI: variable registration, batched get/set,
sub-stepping, NaN refusal, exception capture, FMU state. The component owns only physics.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from .ports import Port, check_ports


@runtime_checkable
class Component(Protocol):
    """What a physics core offers the FMU adapter (the spec for the per-component classes).

    Life cycle, as driven by the adapter:
      1. `factory(vehicle_path)` builds the component from the vehicle file. It must set `ports`
         (the structure: which ports exist, in which order, with the vehicle's values as the start
         values of the parameter ports) and `internal_step`. Called at FMU build time and at every
         instantiation; must be cheap and deterministic.
      2. `configure(parameters)` once, when initialization mode ends: `parameters` maps every
         parameter port name to its value (the start value, or what the master or an .ssv set).
         Build the core from these values (not from the file), so parameter changes take effect.
         Reset the state to the initial state.
      3. `outputs()` the outputs at the initial time, in output-port order (the master exchanges
         them before the first step, so the first step's inputs are consistent).
      4. `step(t, dt, inputs)` advances the core by one internal step dt <= internal_step from
         time t with `inputs` (input-port order, held constant over the step) and returns the
         outputs at t + dt (output-port order). The adapter sub-steps: a communication step H is
         split into ceil(H / internal_step) equal steps. Inputs are finite (the adapter refuses
         NaN/inf before calling); all-zero inputs must be survivable (a zero quaternion means
         identity, etc.). Raise an exception for anything physically unusable: the adapter turns
         it into fmi2Discard with the message in the FMU log and restores the state get_state()
         gave before the step (so a step replaces its state objects, never mutates them in place).
      5. `get_state()` / `set_state(state)`: the complete internal state as numbers, numpy arrays,
         tuples/lists, dicts and dataclasses of those (fmi/state.py maps it to named float64 arrays;
         fields with compare=False are caches, restored as None); set_state(get_state()) followed by
         the same step must reproduce the outputs bit for bit (the master rolls back steps with it).
    Arrays passed in are owned by the adapter: copy what you keep.
    """

    ports: tuple[Port, ...]
    internal_step: float

    def configure(self, parameters: Mapping[str, float]) -> None: ...

    def outputs(self) -> np.ndarray: ...

    def step(self, t: float, dt: float, inputs: np.ndarray) -> np.ndarray: ...

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...


@dataclass(frozen=True)
class ComponentSpec:
    """One FMU of a system: its element name in the SSD, its FMU model name, its core's factory.

    `factory` is "package.module:function"; the function takes the vehicle file's path and
    returns a `Component`. The FMU imports it from the host Python at instantiation. `pythonfmu_only`: the
    component runs in the host's Python by design (Visualizer.fmu, a viewer), so a native build of its system
    builds it with pythonfmu.
    """

    name: str  # SSD element name, e.g. "dynamics"
    model: str  # FMU model identifier and class name, e.g. "RigidBodyDynamics"
    factory: str  # e.g. "raybot_fmu.multibody.fmu:make_component"
    pythonfmu_only: bool = False

    def __post_init__(self):
        if not self.name.isidentifier() or not self.model.isidentifier():
            raise ValueError(f"component '{self.name}' / model '{self.model}' must be identifiers")
        if self.factory.count(":") != 1:
            raise ValueError(f"component '{self.name}': factory must be 'module:function', got '{self.factory}'")

    def create(self, vehicle: Path) -> Component:
        """Import the factory and build the component for `vehicle`; check its ports."""
        component = load_factory(self.factory)(Path(vehicle))
        check_component(component, self.name)
        return component


def load_factory(factory: str) -> Callable[[Path], Component]:
    module, _, function = factory.partition(":")
    return getattr(importlib.import_module(module), function)


def check_component(component: Any, owner: str) -> None:
    """Refuse an object that does not implement the protocol or declares bad ports."""
    if not isinstance(component, Component):
        raise TypeError(f"{owner}: {type(component).__name__} does not implement the Component protocol")
    check_ports(component.ports, owner)
    if not component.internal_step > 0:
        raise ValueError(f"{owner}: internal_step must be positive, got {component.internal_step}")
