"""The ModelStructure of an FMU: which inputs each output depends on directly (both builds declare it).

A component with step Functions (`compiled.StepFunctions`) has its dependencies read from the step's
structural sparsity; any other component declares none (`None`: FMI then assumes every output depends
on every input).
"""

from __future__ import annotations

from typing import Sequence

import casadi
import numpy as np

from ..compiled import StepFunctions
from .ports import Port


def dependencies(ports: Sequence[Port], functions: StepFunctions) -> dict[int, list[int]]:
    """Output value reference -> the input value references it depends on directly: the structural
    sparsity of d y / d u of step at h = 0 (what reaches y only through the state integrated over the step
    vanishes there; a state output depends on no input, a load computed from an input does). A component
    whose outputs are its state (functions.feedthrough False: the dynamics) declares none."""
    inputs = [vr for vr, p in enumerate(ports) if p.causality == "input"]
    outputs = [vr for vr, p in enumerate(ports) if p.causality == "output"]
    if not functions.feedthrough:
        return no_feedthrough(ports)
    step = functions.step
    symbol = casadi.SX if step.is_a("SXFunction") else casadi.MX
    x, u, c = (symbol.sym(n, step.size_in(i)) for i, n in enumerate("xuc"))
    at_zero = casadi.Function("y_at_h0", [x, u, c], [casadi.vec(step.call([x, u, c, symbol(0.0)])[1])])
    sparsity = np.array(casadi.DM(at_zero.jac_sparsity(0, 1), 1)) != 0  # propagated, no Jacobian formed
    return {vr: [inputs[j] for j in np.flatnonzero(sparsity[i])] for i, vr in enumerate(outputs)}


def no_feedthrough(ports: Sequence[Port]) -> dict[int, list[int]]:
    """Every output depends on no input directly (its outputs are its state)."""
    return {vr: [] for vr, p in enumerate(ports) if p.causality == "output"}


def component_dependencies(component) -> dict[int, list[int]] | None:
    """`dependencies` of a component with step Functions (its `functions`), else None; one that says it has no
    feedthrough (`feedthrough` False, known without tracing: the dynamics) declares none."""
    if not hasattr(type(component), "functions"):
        return None
    if not getattr(component, "feedthrough", True):
        return no_feedthrough(component.ports)
    functions = component.functions
    return dependencies(component.ports, functions) if isinstance(functions, StepFunctions) else None
