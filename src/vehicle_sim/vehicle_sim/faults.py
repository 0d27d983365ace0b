"""Fault specifications: what can be injected into the plant, with onset and optional end.

The kinds and their magnitudes are those of ftc_msgs/FaultEvent (one vocabulary for the
scenario files, the InjectFault service and the recorded events). How each kind changes the
plant is implemented in :mod:`vehicle_sim.plant`; this module only describes and validates.

Seed mapping (docs/equations.md 1.10, 2.8, 4.3 item 5):
  * seed 000 case 1: ``front_steer_gain`` magnitude 2 from 5 s;
  * seed 000 case 2: ``dynamic_input`` (additive sine yaw moment) on target ``body``;
  * seed 001: ``front_steer_efficiency`` magnitude 0.5 from 3.6 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from ftc_common.wheels import WHEELS

STEER_TARGETS: Final = ("front_steer", "rear_steer")
BODY: Final = "body"

#: kind -> (allowed targets, (magnitude min, magnitude max), meaning of magnitude)
FAULT_KINDS: Final[dict[str, tuple[tuple[str, ...], tuple[float, float], str]]] = {
    "front_steer_gain": (("front_steer",), (-5.0, 5.0),
                         "applied angle = magnitude * commanded angle [-]"),
    "front_steer_efficiency": (("front_steer",), (0.0, 1.0),
                               "servo tracks magnitude * commanded angle [-]"),
    "steer_stuck": (STEER_TARGETS, (0.0, 0.0),
                    "steering held at its angle at onset (magnitude unused, 0)"),
    "steer_offset": (STEER_TARGETS, (-0.5, 0.5), "applied angle = command + magnitude [rad]"),
    "motor_loss": (WHEELS, (0.0, 1.0), "motor delivers magnitude * commanded torque [-]"),
    "motor_dead": (WHEELS, (0.0, 0.0), "motor delivers 0 N m (magnitude unused, 0)"),
    "dynamic_input": ((BODY,), (-20000.0, 20000.0),
                      "additive yaw moment amplitude [N m]: magnitude*sin(2*pi*f*(t - onset))"),
}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``kind`` acting on ``target`` from ``onset_s`` until ``end_s`` (None = never).

    ``frequency_hz`` is used by ``dynamic_input`` only and must then be > 0.
    ``lateral_force_n`` (dynamic_input only) adds a sine lateral force at the CG with the
    same phase [N], amplitude in newtons.
    """

    kind: str
    target: str
    magnitude: float
    onset_s: float
    end_s: float | None = None
    frequency_hz: float = 0.0
    lateral_force_n: float = 0.0

    def __post_init__(self) -> None:
        problem = fault_problem(self)
        if problem:
            raise ValueError(problem)

    def active(self, t: float) -> bool:
        """True while the fault acts on the plant: onset_s <= t < end_s."""
        return t >= self.onset_s and (self.end_s is None or t < self.end_s)


def fault_problem(spec: FaultSpec) -> str | None:
    """Why ``spec`` is invalid, in one sentence naming the field and allowed values; else None."""
    if spec.kind not in FAULT_KINDS:
        return f"kind {spec.kind!r} is unknown; allowed: {', '.join(FAULT_KINDS)}"
    targets, (lo, hi), meaning = FAULT_KINDS[spec.kind]
    if spec.target not in targets:
        return f"target {spec.target!r} is not allowed for {spec.kind}; allowed: {', '.join(targets)}"
    for name in ("magnitude", "onset_s", "frequency_hz", "lateral_force_n", "end_s"):
        value = getattr(spec, name)
        if name == "end_s" and value is None:
            continue
        # NaN and inf are refused here, before any range test (NaN compares False with
        # every bound, and a NaN or infinite time would read as "now" or "for ever")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} must be a finite number, got {value!r}"
    if not lo <= spec.magnitude <= hi:
        return f"magnitude {spec.magnitude} is out of range [{lo}, {hi}] for {spec.kind} ({meaning})"
    if spec.onset_s < 0.0:
        return f"onset_s must be >= 0 s, got {spec.onset_s}"
    if spec.end_s is not None and not spec.end_s > spec.onset_s:
        return f"end_s must be a finite time after onset_s ({spec.onset_s} s), got {spec.end_s}"
    if spec.kind == "dynamic_input":
        if not 0.0 < spec.frequency_hz <= 50.0:
            return f"frequency_hz {spec.frequency_hz} is out of range (0, 50] Hz for dynamic_input"
        if not -20000.0 <= spec.lateral_force_n <= 20000.0:
            return f"lateral_force_n {spec.lateral_force_n} is out of range [-20000, 20000] N"
    elif spec.frequency_hz != 0.0 or spec.lateral_force_n != 0.0:
        return f"frequency_hz and lateral_force_n apply to dynamic_input only, not {spec.kind}"
    return None
