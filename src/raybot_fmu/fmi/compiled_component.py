"""One Component for every whole step: a `compiled.StepFunctions` pair behind the FMI component protocol.

The ports declare the layout (parameters p, inputs u, outputs y, in port order, as the Functions take
them); the output ports' start values become configure's y0 at the parameters' start values. The
Functions are evaluated compiled (`compiled.loaded`, each Function in its own library, so a step is
compiled once whether a component or the monolithic run asks for it: the C the native FMUs carry, or
CasADi's virtual machine without a compiler; a `compiled.Recipe` found in the cache is loaded without
tracing), through buffers bound once. configure evaluates configure(p) and
refuses a status k > 0 naming parameter k-1 and the rule it breaks; step evaluates step(x, u, c, h);
the state is x (and the last outputs), as numpy copies. `status` holds the last step's (code, value).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from ..compiled import Recipe, StepFunctions, flat_kernel, loaded
from ..errors import RaybotError
from .ports import Port


class ParameterValueError(RaybotError):
    """A parameter value the component cannot use: names the parameter, its value and the rule."""

    def __init__(self, owner: str, name: str, value: float, rule: str):
        self.name, self.value, self.rule = name, value, rule
        super().__init__(f"{owner}: parameter '{name}' = {value!r} refused: {rule}")


class CompiledComponent:
    """`fmi.component.Component` over a StepFunctions pair whose p, u, y follow the ports' order.

    `functions` may be a StepFunctions or a `compiled.Recipe` of one: then it is traced on first use of
    `functions`, so that the ports (what the SSD, the docs and the modelDescription need) cost no tracing, and
    the first configure (or `ports`, `internal_step`) loads its compiled Functions from the cache without
    tracing when they are there (else traces it and compiles the C; without a C compiler CasADi's virtual
    machine evaluates them). `internal_step` given: the component's h_max at the parameters' start values,
    known without loading; else it is configure's. `output_starts`: the output ports' start values are
    configure's y0; False keeps the declared ones (they must equal y0: a test checks it per component)."""

    def __init__(self, owner: str, ports: Sequence[Port], functions, *, internal_step: float | None = None,
                 output_starts: bool = True):
        self.owner, self._ports, self._recipe = owner, tuple(ports), functions
        self._functions = functions if isinstance(functions, StepFunctions) else None
        self._output_starts, self._internal_step = output_starts, internal_step
        self.parameter_names = [p.name for p in self._ports if p.causality == "parameter"]
        self._compiled = self._configure = self._step = None
        self.status = np.zeros(2)

    @property
    def recipe(self) -> Recipe | None:
        """The Recipe the StepFunctions are traced from (what keys their trace), None when given traced."""
        return self._recipe if isinstance(self._recipe, Recipe) else None

    @property
    def functions(self) -> StepFunctions:
        """The traced StepFunctions (traced here on first use for a Recipe)."""
        if self._functions is None:
            self._functions = self._checked(self._recipe())
        return self._functions

    def _checked(self, functions: StepFunctions) -> StepFunctions:
        kinds = {c: [p for p in self._ports if p.causality == c] for c in ("parameter", "input", "output")}
        sizes = functions.sizes
        if (len(kinds["parameter"]), len(kinds["input"]), len(kinds["output"])) != (sizes["p"], sizes["u"], sizes["y"]):
            raise ValueError(f"{self.owner}: {len(kinds['parameter'])} parameter, {len(kinds['input'])} input and "
                             f"{len(kinds['output'])} output ports, but the step Functions take p, u, y of sizes "
                             f"{sizes['p']}, {sizes['u']}, {sizes['y']}")
        return functions

    def _loaded(self) -> StepFunctions:
        """The StepFunctions compiled and loaded (compiled.loaded; a Recipe from the cache without tracing)."""
        if self._compiled is None:
            self._compiled = self._checked(loaded(self._recipe, traced_result=self._functions))
        return self._compiled

    @property
    def feedthrough(self) -> bool:
        """StepFunctions.feedthrough (from the cache without tracing when it has the Recipe)."""
        return (self._functions or self._loaded()).feedthrough

    def _defaults(self) -> tuple[np.ndarray, ...]:
        """configure's (x0, y0, c, h_max, status) at the parameters' start values."""
        p = [q.start for q in self._ports if q.causality == "parameter"]
        return tuple(np.array(a).ravel() for a in self._loaded().configure(p))

    @property
    def ports(self) -> tuple[Port, ...]:
        if self._output_starts:
            y0 = iter(self._defaults()[1].tolist())
            self._ports = tuple(replace(p, start=next(y0)) if p.causality == "output" else p for p in self._ports)
            self._output_starts = False
        return self._ports

    @property
    def internal_step(self) -> float:
        if self._internal_step is None:
            self._internal_step = float(self._defaults()[3][0])
        return self._internal_step

    @internal_step.setter
    def internal_step(self, value: float) -> None:
        self._internal_step = value

    def configure(self, parameters: Mapping[str, float]) -> None:
        if self._configure is None:
            self._configure, self._step = flat_kernel(self._loaded().configure), flat_kernel(self._loaded().step)
        p = np.array([parameters[name] for name in self.parameter_names], dtype=float)
        x0, y0, c, h_max, status = (a.copy() for a in self._configure(p))
        if status[0] != 0:
            k = int(status[0]) - 1
            reasons = self._loaded().reasons
            rule = reasons[k] if k < len(reasons) else "unusable"
            raise ParameterValueError(self.owner, self.parameter_names[k], float(p[k]), rule)
        self.x, self.y, self.c, self.internal_step = x0, y0, c, float(h_max[0])
        self.status = np.zeros(2)

    def _configured(self) -> None:
        """Configure at the parameters' start values if nothing configured the component yet."""
        if self._configure is None:
            self.configure({p.name: p.start for p in self._ports if p.causality == "parameter"})

    def outputs(self) -> np.ndarray:
        self._configured()
        return self.y.copy()

    def step(self, t: float, dt: float, inputs: np.ndarray) -> np.ndarray:
        self._configured()
        x, y, status = self._step(self.x, inputs, self.c, dt)
        self.x, self.y, self.status = x.copy(), y.copy(), status.copy()
        return self.y.copy()

    def get_state(self):
        self._configured()
        return self.x.copy(), self.y.copy()

    def set_state(self, state) -> None:
        self.x, self.y = (np.array(s, dtype=float) for s in state)
