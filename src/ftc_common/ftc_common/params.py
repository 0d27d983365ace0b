"""Parameter descriptors of the nodes (pure: no rclpy; the ROS descriptors are made from them
in :func:`ftc_common.ros_io.declare_from_config`)."""
from __future__ import annotations

from collections.abc import Sequence


class ParamSpec:
    """Description and inclusive range of one node parameter (the default lives in config YAML)."""

    def __init__(self, description: str, lo: float | None = None, hi: float | None = None,
                 choices: Sequence[str] | None = None) -> None:
        self.description, self.lo, self.hi, self.choices = description, lo, hi, choices

    def __repr__(self) -> str:
        return f"ParamSpec({self.description!r}, {self.lo!r}, {self.hi!r}, {self.choices!r})"
