"""Path tracking: the path-relative errors the controllers read, from localisation and a
published path (docs/equations.md 1.3 quantities, 1.12 reconstruction). Pure (no rclpy).

The reference path arrives as a nav_msgs/Path (``/reference/path``, published once, transient
local) and is rebuilt into a smooth :class:`ftc_common.paths.Path` with curvature
(:func:`ftc_common.reference_path.path_from_message`); each period the localisation pose
(nav_msgs/Odometry: position, heading) is projected onto it (:meth:`Path.project`: foot point,
lateral offset e > 0 left of the path, heading error psi = wrap(psi_h - psi_d) in (-pi, pi],
curvature rho > 0 turning left, arc length s).

The projection is tracked along the path: each period starts from the previous foot point,
and the first from s = 0 (the path's start), so a closed or self-overlapping path (a full
circle, whose end is where it starts) is followed on the branch the car is on and never jumps
to the far end. A new path message restarts the tracking at its s = 0. Beyond the path's end
the errors are measured to the end tangent's straight extension (the car has run out of
path); :attr:`PathTracker.past_end` says so, and the stage reports it once on /diagnostics.

nav_msgs/Path carries no speed: the reference speed is the stage's parameter
``reference_speed`` (the launcher sets it from the scenario's ``speed``; on a vehicle, the
team's parameter file), copied into every PathMeasurement. The longitudinal speed is the
odometry's ground speed |v| (planar norm of its twist, negative when its body-x component
is), the speed the simulator's sensor reports.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ftc_common.params import param
from ftc_common.paths import Path, Projection
from ftc_common.reference_path import PathOfMessage


@dataclass(frozen=True)
class PathTrackerParams:
    """The tracker's parameter (node parameter of the same name)."""

    reference_speed: float = param(16.6667, "[m/s] speed target copied into every path "
                                   "measurement (nav_msgs/Path has none; scripts/ftc run sets the "
                                   "scenario's speed)", -5.0, 100.0)


class PathTracker:
    """The path-relative errors of one pose per period along the newest reference path."""

    def __init__(self, reference_speed: float) -> None:
        self.reference_speed = float(reference_speed)
        self._paths = PathOfMessage()
        self.path: Path | None = None
        self._s = 0.0
        #: arc length [m] of the first foot point beyond the path's end (None: not yet)
        self.past_end_s: float | None = None

    @property
    def past_end(self) -> bool:
        """True once a foot point lay beyond the path's end (the car ran out of path)."""
        return self.past_end_s is not None

    def use(self, message: Any) -> None:
        """Follow the path of ``message`` (nav_msgs/Path); a new one restarts the tracking at
        its start. PathFromPosesError (a ValueError) for a path that cannot be followed."""
        path = self._paths(message)
        if path is not self.path:
            self.path, self._s, self.past_end_s = path, 0.0, None

    def track(self, x: float, y: float, heading: float) -> Projection:
        """The foot point of pose (x, y, heading) on the path, tracked from the last one."""
        proj = self.path.project(x, y, heading, s_hint=self._s)
        self._s = proj.s
        if self.past_end_s is None and proj.s > self.path.length:
            self.past_end_s = proj.s
        return proj


def ground_speed(vx: float, vy: float) -> float:
    """|v| of a planar body-frame velocity, with the sign of its forward component."""
    return math.copysign(math.hypot(vx, vy), vx)
