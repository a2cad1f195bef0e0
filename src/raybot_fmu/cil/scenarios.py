"""Controller-in-the-loop scenarios as data: reference schedules, a disturbance, what is measured, thresholds.

Thresholds are requirements of a tail-swimming RayBot at ~0.1-0.2 m/s (docs/cil.md says why each
value): rise and settling in seconds, overshoot as a fraction of the step, RMS error in the tracked
signal's unit, constraint violations as the fraction of time the servo command leaves the servo's
travel or rate (any violation fails).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

TRACKED = {"heading": "rad", "speed": "m/s", "depth": "m"}


@dataclass(frozen=True)
class Thresholds:
    """Upper limits of the metrics (None: not checked)."""

    rise_time: float | None = None  # s
    settling_time: float | None = None  # s
    overshoot: float | None = None  # fraction of the step
    rms_error: float | None = None  # unit of the tracked signal
    violations: float = 0.0  # fraction of time the servo command exceeds travel or rate


@dataclass(frozen=True)
class Scenario:
    """One closed-loop test: `references` are (name, from time [s], value) steps (piecewise constant,
    before the first entry of a name: the vehicle file's value); metrics of `tracked` against its
    reference from `step_time` on (step metrics only if that reference steps there). The vehicle starts
    from its file's initial state, except for the root body's forward speed `initial_speed` (the
    dynamics' initial.v[1] parameter): scenarios start cruising, not from rest."""

    name: str
    description: str
    duration: float  # s
    tracked: str  # heading | speed | depth
    references: tuple[tuple[str, float, float], ...]
    step_time: float  # s
    band: float  # settling band, unit of `tracked`
    thresholds: Thresholds = field(default_factory=Thresholds)
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, inertial, hydro.current[1..3]
    needs_depth: bool = False  # needs depth-loop commands in the contract
    initial_speed: float = 0.0  # m/s, root body's initial surge velocity (body frame), dynamics.initial.v[1]
    from_vehicle: bool = False  # depth_ref values are offsets from the vehicle's initial depth, and the initial
    #                             speed is its initial forward speed (`for_vehicle`)

    def __post_init__(self):
        if self.tracked not in TRACKED:
            raise ValueError(f"scenario '{self.name}': tracked must be one of {tuple(TRACKED)}, got '{self.tracked}'")
        if not 0.0 <= self.step_time < self.duration:
            raise ValueError(f"scenario '{self.name}': need 0 <= step_time < duration")

    def for_vehicle(self, depth: float, speed: float) -> "Scenario":
        """The scenario for a vehicle starting `depth` [m] deep at forward speed `speed` [m/s]: with from_vehicle,
        depth_ref = depth + offset and initial_speed = speed; otherwise unchanged."""
        if not self.from_vehicle:
            return self
        refs = tuple((n, t, depth + v if n == "depth_ref" else v) for n, t, v in self.references)
        return replace(self, references=refs, initial_speed=speed, from_vehicle=False)

    def reference(self, name: str, t: float, default: float) -> float:
        """The value of reference `name` at time t."""
        value = default
        for n, start, v in self.references:
            if n == name and t >= start:
                value = v
        return value


SPEED = 0.12  # m/s, cruise speed of the suite (f A ~ 0.3 Hz rad, below the servo's limit)
DEPTH_STEP = 0.2  # m, down from the vehicle's initial depth (docs/cil.md: the thresholds' measured basis)
DEPTH_SPEED = 0.25  # m/s: the bend holds raybot_dive level only above ~0.17 m/s (trim bend -0.41 rad of its 0.6 at
#                     0.2 m/s, -0.29 at 0.25; control/data/raybot_dive.json), so the depth step swims faster

SUITE = (
    Scenario("heading_step", "cruise at 0.12 m/s, heading 0 -> 0.3 rad at 6 s", 24.0, "heading",
             (("speed_ref", 0.0, SPEED), ("heading_ref", 0.0, 0.0), ("heading_ref", 6.0, 0.3)), 6.0, 0.05,
             Thresholds(rise_time=8.0, settling_time=15.0, overshoot=0.3, rms_error=0.12), initial_speed=SPEED),
    Scenario("speed_change", "cruise at 0.08 m/s, speed 0.08 -> 0.15 m/s at 6 s, heading held", 24.0, "speed",
             (("speed_ref", 0.0, 0.08), ("speed_ref", 6.0, 0.15), ("heading_ref", 0.0, 0.0)), 6.0, 0.015,
             Thresholds(rise_time=10.0, settling_time=15.0, overshoot=0.3, rms_error=0.04), initial_speed=0.08),
    Scenario("current", "heading hold at 0.12 m/s in a 0.05 m/s cross current (inertial +Y)", 20.0, "heading",
             (("speed_ref", 0.0, SPEED), ("heading_ref", 0.0, 0.0)), 5.0, 0.05,
             Thresholds(rms_error=0.1), current=(0.0, 0.05, 0.0), initial_speed=SPEED),
    Scenario("saturation", "from cruise at 0.12 m/s, speed_ref 0.4 m/s, beyond the servo's reach: commands must "
             "stay within the servo", 15.0, "speed", (("speed_ref", 0.0, 0.4), ("heading_ref", 0.0, 0.0)), 5.0, 0.02,
             Thresholds(), initial_speed=SPEED),
    Scenario("depth_change", "from the vehicle's own depth and initial speed, 0.25 m/s, depth +0.2 m at 6 s "
             "through the depth loop (vehicles with one), heading held", 30.0, "depth",
             (("speed_ref", 0.0, DEPTH_SPEED), ("depth_ref", 0.0, 0.0), ("depth_ref", 6.0, DEPTH_STEP),
              ("heading_ref", 0.0, 0.0)), 6.0, 0.03,
             Thresholds(rise_time=8.0, settling_time=15.0, overshoot=0.3, rms_error=0.08), needs_depth=True,
             from_vehicle=True),
)


def scenario(name: str) -> Scenario:
    for s in SUITE:
        if s.name == name:
            return s
    raise KeyError(f"no scenario '{name}' (known: {', '.join(s.name for s in SUITE)})")
