"""Controller configurations: which nodes a run starts besides the simulator and the recorder.

One table serves the multi-process launcher, the in-process runner and the tests, so the
graph a configuration names is spelled once.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class NodeSpec:
    """A node of the graph: where its code and its config YAML live."""

    name: str                 # ROS node name (also the config YAML section)
    package: str              # package holding config/<config_file>
    config_file: str
    module: str               # python module with main() (multi-process) ...
    cls: str                  # ... and the Node subclass (in-process)
    params: dict = field(default_factory=dict)   # run-time parameter overrides


@dataclass(frozen=True)
class Configuration:
    """A controller configuration of EQUATIONS.md / the issues (nominal, no_ftc, ...)."""

    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    required_commands: tuple[str, ...]


SIMULATOR = NodeSpec("vehicle_sim", "vehicle_sim", "simulator.yaml",
                     "vehicle_sim.simulator_node", "SimulatorNode")
RECORDER = NodeSpec("recorder", "ftc_tools", "recorder.yaml", "ftc_tools.recorder", "Recorder")

CONFIGURATIONS: dict[str, Configuration] = {
    "nominal": Configuration(
        "nominal", "baseline LQR path follower with speed keeping, no fault tolerance",
        (NodeSpec("baseline_controller", "ftc_controller", "baseline_controller.yaml",
                  "ftc_controller.baseline_node", "BaselineControllerNode"),),
        ("front_steer", "wheel_torques")),
}

#: Configurations named by the issues that later work implements: name -> where.
PLANNED: dict[str, str] = {
    "no_ftc": "issue 4 (seed-000 pipeline with g_hat forced to 0)",
    "passive_ftc": "issue 4 (observer, fault estimator, SMC, allocator)",
    "active_ftc": "issue 5 (monitor + rear steering)",
    "combined_ftc": "issue 5 (passive chain + monitor + rear steering)",
}


def configuration(name: str) -> Configuration:
    """The configuration called ``name``; ValueError naming the available ones otherwise."""
    if name in CONFIGURATIONS:
        return CONFIGURATIONS[name]
    if name in PLANNED:
        raise ValueError(f"configuration {name!r} is not implemented yet ({PLANNED[name]}); "
                         f"available: {', '.join(CONFIGURATIONS)}")
    raise ValueError(f"unknown configuration {name!r}; available: {', '.join(CONFIGURATIONS)}")
