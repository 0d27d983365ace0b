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


#: The parameters every stage built on a vehicle and a control period takes (the launcher
#: sets them from the scenario; read-only at run time).
VEHICLE = ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path")
PERIOD = ParamSpec("control period [s]", 1e-4, 1.0)

#: dataclass field metadata key of a node parameter's descriptor
PARAM_KEY = "ros_param"


def param(default, description: str, lo: float | None = None, hi: float | None = None,
          choices: Sequence[str] | None = None):
    """A dataclass field that is also a node parameter: its default, and the descriptor the
    node declares it with (description with unit, inclusive range, choices). The one home of
    the parameter: the node's descriptor comes from here and its config YAML is checked
    against the default (tests/test_stage_params.py)."""
    import dataclasses
    return dataclasses.field(default=default, metadata={
        PARAM_KEY: ParamSpec(description, lo, hi, choices)})


def param_specs(cls, exclude: Sequence[str] = ()) -> dict[str, ParamSpec]:
    """The node-parameter descriptors of a parameter dataclass (fields made with
    :func:`param`), by field name."""
    import dataclasses
    return {f.name: f.metadata[PARAM_KEY] for f in dataclasses.fields(cls)
            if PARAM_KEY in f.metadata and f.name not in exclude}


def param_defaults(cls) -> dict:
    """Defaults of the node-parameter fields of a parameter dataclass."""
    import dataclasses
    return {f.name: f.default for f in dataclasses.fields(cls) if PARAM_KEY in f.metadata}
