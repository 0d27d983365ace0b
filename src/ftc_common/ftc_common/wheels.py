"""Wheel naming: the one place that maps wheel names to array indices.

Arrays of per-wheel values in this project are always ordered as :data:`WHEELS`
(front_left, front_right, rear_left, rear_right). Seed 000 numbers its wheels
1 = front-right, 2 = front-left, 3 = rear-left, 4 = rear-right (docs/equations.md section 0);
:data:`SEED000_NUMBER` converts where a paper formula is written in that numbering.
Messages carry named fields (ftc_msgs/WheelValues), never a bare order.
"""
from __future__ import annotations

from typing import Final

WHEELS: Final[tuple[str, ...]] = ("front_left", "front_right", "rear_left", "rear_right")
FL, FR, RL, RR = range(4)
INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(WHEELS)}

#: Seed 000 wheel number (1..4) of each name.
SEED000_NUMBER: Final[dict[str, int]] = {
    "front_right": 1, "front_left": 2, "rear_left": 3, "rear_right": 4}

#: +1 for left wheels (y = +half tread), -1 for right wheels, in WHEELS order.
SIDE: Final[tuple[float, ...]] = (1.0, -1.0, 1.0, -1.0)
#: True for front (steered by delta_f) wheels, in WHEELS order.
IS_FRONT: Final[tuple[bool, ...]] = (True, True, False, False)


def index(name: str) -> int:
    """Array index of a wheel name; raises ValueError naming the allowed names."""
    try:
        return INDEX[name]
    except KeyError:
        raise ValueError(f"unknown wheel {name!r}; expected one of {', '.join(WHEELS)}") from None


def wheel_fields(values) -> dict[str, float]:
    """ftc_msgs/WheelValues fields (name -> value) of four values in WHEELS order."""
    if len(values) != len(WHEELS):
        raise ValueError(f"expected {len(WHEELS)} wheel values ({', '.join(WHEELS)}), got {len(values)}")
    if hasattr(values, "tolist"):
        values = values.tolist()
    fl, fr, rl, rr = values
    return {"front_left": float(fl), "front_right": float(fr), "rear_left": float(rl),
            "rear_right": float(rr)}


def wheel_tuple(msg) -> tuple[float, float, float, float]:
    """Four values in WHEELS order from an ftc_msgs/WheelValues (or a stand-in of it)."""
    return msg.front_left, msg.front_right, msg.rear_left, msg.rear_right
