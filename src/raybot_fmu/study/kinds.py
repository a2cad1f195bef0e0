"""The kinds of run a `raybot-fmu study` can vary: each an experiment's run function and its metrics.

A kind's settings are its function's keyword parameters (their defaults are the settings' defaults):
  swim      experiments.tailbeat.steady_swim  (Fig. 10's point: tail amplitude, cruise speed, Strouhal number)
  glide     experiments.glide.glide           (Fig. 5's point: glide angle and speed of a ballasted glide)
  maneuver  experiments.maneuvers.maneuver    (Fig. 11's runs: where a straight swim, turn or dive ends)
  cosim     experiments.swim.cosim_swim       (the main job: a swim through the vehicle's .ssp with our master;
                                               `ssv:` keys set its FMUs' parameters)
A co-simulated kind's function takes the plant (.ssp bytes, a file of the run) and the .ssv parameters after
the spec.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Callable

from ..experiments import glide, maneuvers, swim, tailbeat


@dataclass(frozen=True)
class Kind:
    function: Callable
    metrics: tuple[str, ...]
    cosimulated: bool = False  # runs an .ssp: takes (spec, plant=, parameters=, **settings)

    @property
    def settings(self) -> dict[str, Any]:
        """The function's keyword parameters and their defaults (all but the vehicle spec, and the plant and the
        parameters of a co-simulated kind)."""
        parameters = list(inspect.signature(self.function).parameters.values())[3 if self.cosimulated else 1:]
        return {p.name: p.default for p in parameters}


KINDS = {"swim": Kind(tailbeat.steady_swim, tailbeat.COLUMNS), "glide": Kind(glide.glide, glide.COLUMNS),
         "maneuver": Kind(maneuvers.maneuver, maneuvers.METRICS),
         "cosim": Kind(swim.cosim_swim, tailbeat.COLUMNS, cosimulated=True)}
