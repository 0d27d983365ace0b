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
    #: parameters filled in from the scenario: any of vehicle, period, mu_road, lane_width_m,
    #: reference_speed, actuator_model_dt (the plant step; ftc_tools.launcher.write_params)
    scenario_params: tuple[str, ...] = ()


@dataclass(frozen=True)
class Configuration:
    """A controller configuration of docs/equations.md / the issues (nominal, no_ftc, ...)."""

    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    required_commands: tuple[str, ...]


SIMULATOR = NodeSpec("vehicle_sim", "vehicle_sim", "simulator.yaml",
                     "vehicle_sim.simulator_node", "SimulatorNode")
RECORDER = NodeSpec("recorder", "ftc_tools", "recorder.yaml", "ftc_tools.recorder", "Recorder")
#: between every configuration's controllers and the vehicle (ftc_controller.command_gate_node)
GATE = NodeSpec("command_gate", "ftc_controller", "command_gate.yaml", "ftc_controller.command_gate_node",
                "CommandGateNode", scenario_params=("vehicle", "period"))

SEED000 = ("vehicle", "period", "mu_road")

#: first in every configuration: the path measurement every follower reads, from the
#: localisation odometry and /reference/path (ftc_controller.path_tracker)
PATH_TRACKER = NodeSpec("path_tracker", "ftc_controller", "path_tracker.yaml",
                        "ftc_controller.path_tracker_node", "PathTrackerNode",
                        scenario_params=("reference_speed",))


def _seed000_chain(without_ftc: bool, isolation: bool = False) -> tuple[NodeSpec, ...]:
    """Observer -> fault estimator -> SMC -> allocator (docs/equations.md 1.9), optionally
    "without FTC", or with the allocator reading the monitor's fault isolation."""
    smc = {"use_fault_estimate": False} if without_ftc else {}
    allocator = {"kf_mode": "fixed"} if without_ftc else {}
    if isolation:
        allocator["use_isolation"] = True
    return (
        PATH_TRACKER,
        NodeSpec("observer", "ftc_observer", "observer.yaml", "ftc_observer.observer_node",
                 "ObserverNode", scenario_params=("vehicle", "period")),
        NodeSpec("fault_estimator", "ftc_observer", "fault_estimator.yaml",
                 "ftc_observer.fault_estimator_node", "FaultEstimatorNode",
                 scenario_params=("vehicle", "period")),
        NodeSpec("smc_controller", "ftc_controller", "smc_controller.yaml",
                 "ftc_controller.smc_node", "SmcNode", params=smc, scenario_params=SEED000),
        NodeSpec("torque_allocator", "ftc_allocator", "torque_allocator.yaml",
                 "ftc_allocator.allocator_node", "AllocatorNode", params=allocator,
                 scenario_params=SEED000),
    )


def _monitor_and_rear(fault_estimate_threshold: float = 0.0, rear: dict | None = None) -> tuple[NodeSpec, ...]:
    """Residual-threshold monitor + rear-steer controller (seed 001, docs/equations.md 2.2-2.6)."""
    monitor = {"fault_estimate_threshold": fault_estimate_threshold} if fault_estimate_threshold else {}
    return (
        NodeSpec("fault_monitor", "fault_monitor", "fault_monitor.yaml", "fault_monitor.monitor_node",
                 "MonitorNode", params=monitor, scenario_params=("period", "lane_width_m")),
        _rear_steer(rear),
    )


def _rear_steer(rear: dict | None = None) -> NodeSpec:
    """The rear-steer controller (seed 001, docs/equations.md 2.3-2.6) with gain overrides."""
    return NodeSpec("rear_steer_controller", "ftc_controller", "rear_steer_controller.yaml",
                    "ftc_controller.rear_steer_node", "RearSteerNode", params=dict(rear or {}),
                    scenario_params=("vehicle", "period"))


#: ||g_hat|| threshold of combined_ftc's second residual: above the largest fault-free value
#: measured on the shipped scenarios (2.65 on the double lane change at ~0.7 g, tyre-model
#: mismatch), below the fault's (front_steer_efficiency 0.5 trips 0.23 s after onset).
COMBINED_G_HAT_THRESHOLD = 3.0
#: combined_ftc's rear outer loop (eq 24 gains), slower than seed 001's K0 = K1 = 4: the SMC
#: takes the rear angle as a known input (docs/equations.md 4.3), so a rear loop as fast as its
#: surface (2 rad/s vs 4) sees no response, runs to its 10 deg stop and saturates the yaw
#: moment (double lane change: 1.34 m, out of the lane). wn 0.5 rad/s, zeta 0.7: 0.258 m
#: (passive 0.311, active 0.347), rear angle 4.2 deg; case 2 0.161 m (passive 0.166).
COMBINED_REAR_GAINS = {"K0": 0.25, "K1": 0.7}

#: the learned detector (fault_monitor.learned_monitor_node) in place of the threshold monitor
LEARNED_MONITOR = NodeSpec("learned_monitor", "fault_monitor", "learned_monitor.yaml",
                           "fault_monitor.learned_monitor_node", "LearnedMonitorNode",
                           scenario_params=("vehicle", "period", "actuator_model_dt"))

CONFIGURATIONS: dict[str, Configuration] = {
    "nominal": Configuration(
        "nominal", "baseline LQR path follower with speed keeping, no fault tolerance",
        (PATH_TRACKER,
         NodeSpec("baseline_controller", "ftc_controller", "baseline_controller.yaml",
                  "ftc_controller.baseline_node", "BaselineControllerNode",
                  scenario_params=("vehicle",)),),
        ("front_steer", "wheel_torques")),
    "passive_ftc": Configuration(
        "passive_ftc", "seed 000: sliding-mode observer, time-delay fault estimator, SMC, "
        "orientated tyre-force allocation", _seed000_chain(without_ftc=False),
        ("front_steer", "wheel_torques")),
    "no_ftc": Configuration(
        "no_ftc", "seed 000 pipeline without FTC: g_hat forced to 0 (tau = epsilon), fixed kf",
        _seed000_chain(without_ftc=True), ("front_steer", "wheel_torques")),
    "active_ftc": Configuration(
        "active_ftc", "seed 001: nominal front steering + residual-threshold monitor + rear steering "
        "(flatness reference, backstepping torque)",
        (PATH_TRACKER,
         NodeSpec("front_nominal_controller", "ftc_controller", "front_nominal_controller.yaml",
                  "ftc_controller.front_nominal_node", "FrontNominalNode",
                  scenario_params=("vehicle", "period")), *_monitor_and_rear()),
        ("front_steer", "wheel_torques", "rear_steer")),
    "combined_ftc": Configuration(
        "combined_ftc", "passive seed-000 chain + monitor (lateral and ||g_hat|| residuals) + rear steering",
        (*_seed000_chain(without_ftc=False), *_monitor_and_rear(COMBINED_G_HAT_THRESHOLD, COMBINED_REAR_GAINS)),
        ("front_steer", "wheel_torques", "rear_steer")),
    "learned_ftc": Configuration(
        "learned_ftc", "passive seed-000 chain + learned detector (decision tree on online frame "
        "features, isolating the failed actuator; the allocator drops an isolated failed motor) "
        "+ rear steering",
        (*_seed000_chain(without_ftc=False, isolation=True), LEARNED_MONITOR,
         _rear_steer(COMBINED_REAR_GAINS)),
        ("front_steer", "wheel_torques", "rear_steer")),
}

#: Configurations named by the issues that later work implements: name -> where.
PLANNED: dict[str, str] = {
}


def stage_specs() -> dict:
    """Every stage of every package, by node name (:class:`ftc_common.stage_spec.StageSpec`)."""
    from fault_monitor.stages import STAGES as MONITOR_STAGES
    from ftc_allocator.stages import STAGES as ALLOCATOR_STAGES
    from ftc_controller.stages import STAGES as CONTROLLER_STAGES
    from ftc_observer.stages import STAGES as OBSERVER_STAGES

    return {spec.name: spec for spec in (*OBSERVER_STAGES, *CONTROLLER_STAGES, *ALLOCATOR_STAGES,
                                         *MONITOR_STAGES)}


def stage_spec(name: str):
    """The stage spec of node ``name`` (or of one of its aliases, e.g. 'smc')."""
    specs = stage_specs()
    if name in specs:
        return specs[name]
    for spec in specs.values():
        if name in spec.aliases:
            return spec
    raise ValueError(f"unknown stage {name!r}; stages: {', '.join(sorted(specs))}")


def check_node_params(values: dict, where: str) -> None:
    """Refuse, in one sentence naming ``where``, the key and the allowed names, a mapping node
    -> parameters (a scenario's ``controller.params``) with an unknown node, an unknown
    parameter, or a value outside its descriptor's range or choices."""
    from ftc_common.node_config import config_defaults

    from ftc_common.params import param_specs
    from ftc_controller.command_gate import GateParams

    specs = {name: (spec.package, spec.config_file, dict(spec.params), None)
             for name, spec in stage_specs().items()}
    # the gate's safe-command parameters (what it is wired to is the launcher's)
    specs[GATE.name] = (GATE.package, GATE.config_file, param_specs(GateParams), set(param_specs(GateParams)))
    for node, params in dict(values or {}).items():
        if node not in specs:
            raise ValueError(f"{where}: controller.params.{node}: unknown node; allowed: "
                             f"{', '.join(sorted(specs))}")
        package, config_file, descriptors, allowed = specs[node]
        if not isinstance(params, dict) and not hasattr(params, "items"):
            raise ValueError(f"{where}: controller.params.{node}: expected a mapping of parameter "
                             f"names to values, got {params!r}")
        defaults = config_defaults(package, config_file, node)
        defaults.pop("use_sim_time", None)
        if allowed is not None:
            defaults = {k: v for k, v in defaults.items() if k in allowed}
        for name, value in dict(params).items():
            key = f"controller.params.{node}.{name}"
            if name not in defaults:
                raise ValueError(f"{where}: {key}: unknown parameter of {node}; allowed: "
                                 f"{', '.join(sorted(defaults))}")
            _check_value(where, key, value, defaults[name], descriptors.get(name))


def _check_value(where: str, key: str, value, default, desc) -> None:
    """The checks rclpy applies at node start (type of the default, descriptor range and
    choices), made before the run so a typo costs no run."""
    import math
    number = (int, float)
    if isinstance(default, bool) or isinstance(value, bool):
        ok = isinstance(value, bool) and isinstance(default, bool)
    elif isinstance(default, number):
        ok = isinstance(value, number) and (isinstance(default, float) or isinstance(value, int))
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple)) and (
            not default or all(isinstance(v, type(default[0])) or
                               (isinstance(default[0], float) and isinstance(v, int)) for v in value))
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ValueError(f"{where}: {key}: {value!r} has the wrong type; expected a value like "
                         f"the default {default!r}")
    if desc is None:
        return
    if desc.choices and value not in desc.choices:
        raise ValueError(f"{where}: {key}: {value!r} is not allowed; allowed: {', '.join(desc.choices)}")
    if desc.lo is not None and isinstance(value, number) and not isinstance(value, bool):
        if not (math.isfinite(value) and desc.lo <= value <= desc.hi):
            raise ValueError(f"{where}: {key}: {value!r} is outside [{desc.lo}, {desc.hi}]"
                             f" ({desc.description})")


def configuration(name: str) -> Configuration:
    """The configuration called ``name``; ValueError naming the available ones otherwise."""
    if name in CONFIGURATIONS:
        return CONFIGURATIONS[name]
    if name in PLANNED:
        raise ValueError(f"configuration {name!r} is not implemented yet ({PLANNED[name]}); "
                         f"available: {', '.join(CONFIGURATIONS)}")
    raise ValueError(f"unknown configuration {name!r}; available: {', '.join(CONFIGURATIONS)}")
