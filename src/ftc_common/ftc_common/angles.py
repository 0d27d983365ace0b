"""Angle wrapping: the project's one convention (docs/equations.md section 0).

Headings, heading errors and courses are wrapped to (-pi, pi]: +pi is kept, -pi becomes +pi,
so a vehicle pointing exactly backwards has heading error +pi whichever way it turned.
"""
from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to (-pi, pi]."""
    return math.pi - (math.pi - angle) % TWO_PI
