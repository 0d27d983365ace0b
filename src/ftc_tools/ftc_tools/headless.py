"""
Headless closed loop: a configuration's node graph without ROS, stage for stage.

The stages are the nodes' own declarations (:class:`ftc_common.stage_spec.StageSpec` in each
package's ``stages.py``, looked up by :func:`ftc_tools.configurations.stage_spec`), run by
:class:`HeadlessStage` as ``StageNode`` runs them (inputs of one stamp, previous-period
inputs, hold-last-output on InvalidInput, the spec's initial outputs before the first valid
period), built from the same parameters: each node's config-YAML defaults, then what the
launcher sets from the scenario (:func:`ftc_tools.launcher.write_params`: vehicle, period,
mu_road, scenario, lane width and the configuration's own settings, then the scenario's
``controller.params``), then ``overrides``. The simulator's side is
:mod:`vehicle_sim.sim_io`, shared with the simulator node: it fills the message stand-ins
(``types.SimpleNamespace`` trees with the message field names) and applies the commands.
One lockstep period k of the graph, in the same order:

0. before the first sample the simulator publishes the reference path once
   (/reference/path, its knots as poses: :func:`reference_path_message`), which the stages
   that read it (path tracker, rear steering) get every period as their latched input;
1. the simulator publishes sample k (t_k = k*period): GNSS odometry, IMU, actuator state,
   ground truth (path projection and odometry);
2. every stage of the configuration runs in the order of the topics it reads and writes
   (:func:`ftc_common.stage_spec.order_stages`: path tracker -> observer -> fault estimator
   -> SMC -> allocator, or baseline, or nominal front steering; then monitor -> rear
   steering), with its inputs stamped t_k and its previous-period inputs (the upper-layer
   command of t_k-1 for the observer and the fault estimator; None at k = 0);
3. the simulator applies the commands stamped t_k as its callbacks do (a non-finite command
   is ignored, the last valid one held; the rear command sets angle or torque mode) and
   integrates [t_k, t_k+1].

The run ends like the graph's: the last sample k = n (t_n = duration) is published and
answered by the stages (the recorder keeps those answers) but not integrated. Everything
published is kept as in a bag (:class:`MemoryRun`, topic -> stamp -> message), so the
graph's metrics (:func:`ftc_tools.run_metrics.metrics_from_bag`) are computed by the same
functions (:func:`graph_metrics`, ``HeadlessRun.metrics``): they equal a graph run's
(``test_headless.py`` checks it against an in-process graph run).
wall_time_s and real_time_factor differ by nature.

Configurations: all of :data:`ftc_tools.configurations.CONFIGURATIONS` (nominal,
passive_ftc, no_ftc, active_ftc, combined_ftc). ``overrides`` maps a node name (or a stage
alias of :data:`ALIASES`, e.g. 'smc') to node parameters (the names of its config YAML),
applied last; unknown nodes or parameters raise ValueError, overrides of nodes the
configuration does not run are checked and unused.

``python -m ftc_tools.headless`` prints the acceptance and monitor metrics of a scenario x
configuration matrix (:func:`acceptance_metrics`, :func:`format_matrix`); ``--set
[CONFIG:]NODE.PARAM=VALUE`` overrides a node parameter (in every configuration, or in CONFIG
only), e.g. ``--set combined_ftc:rear_steer_controller.K0=0.25``. Pure python: no rclpy.
"""
from __future__ import annotations

import argparse
import copy
from dataclasses import dataclass, field
import math
from pathlib import Path
import sys
import tempfile
import time
from collections import defaultdict
from types import MappingProxyType, SimpleNamespace
from typing import Any, ClassVar, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from ftc_common import topics
from ftc_common.node_config import config_defaults, read_ros_parameters
from ftc_common.stage_spec import StageSpec, order_stages, without_execution
from ftc_common.validation import InvalidInput
from ftc_common.vehicle import load_vehicle_params
from ftc_common.wheels import wheel_tuple
from fault_monitor.stages import LearnedMonitorStage, MonitorStage
from ftc_tools import configurations as graph_configurations
from ftc_tools import fused_loop
from ftc_tools.series_columns import SERIES_COLUMNS, WIDTH
from ftc_tools.configurations import stage_spec
from ftc_tools.run_metrics import RecordedRun
from vehicle_sim import sim_io
from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import Scenario, load_scenario
from vehicle_sim.simulation import Simulation, StepOutputs

FloatArray = NDArray[np.float64]

CONFIGURATIONS = tuple(graph_configurations.CONFIGURATIONS)
#: Stage aliases accepted as ``overrides`` keys -> node names.
ALIASES = {'tde': 'fault_estimator', 'smc': 'smc_controller', 'allocator': 'torque_allocator',
           'baseline': 'baseline_controller', 'monitor': 'fault_monitor',
           'rear_steer': 'rear_steer_controller', 'front_nominal': 'front_nominal_controller'}
#: Scenarios of the default matrix: seed 000 cases, seed 001's double lane change (each with its
#: fault-free variant) and the steady-state circle.
DEFAULT_SCENARIOS = ('chen2019_case1_lane_change', 'chen2019_case1_lane_change_nofault',
                     'chen2019_case2_circle', 'chen2019_case2_circle_nofault',
                     'haddad2014_double_lane_change', 'haddad2014_double_lane_change_nofault',
                     'steady_state_circle')


# --- message stand-ins (the simulator node's and the stage nodes' messages) -----------------

_ns = SimpleNamespace     # a message stand-in: SimpleNamespace(**fields)


def time_stamp(t: float) -> SimpleNamespace:
    """builtin_interfaces/Time of ``t`` s, rounded to the nanosecond (ros_io.time_from_seconds)."""
    ns = int(round(t * 1e9))
    return _ns(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: Any) -> float:
    """Seconds of a Time (ros_io.seconds_from_time)."""
    return stamp.sec + stamp.nanosec * 1e-9


#: (stamp, frame_id -> header) of the last stamp: the messages of one period share their
#: headers (equal content; nothing mutates a stand-in's header, _restamped replaces it).
_header_cache: tuple[Any, dict[str, SimpleNamespace]] = (None, {})


def _header(stamp: Any, frame_id: str) -> SimpleNamespace:
    global _header_cache
    last, headers = _header_cache
    if stamp is not last:
        headers = {}
        _header_cache = (stamp, headers)
    header = headers.get(frame_id)
    if header is None:
        header = headers[frame_id] = _ns(stamp=stamp, frame_id=frame_id)
    return header


def _wheels() -> SimpleNamespace:
    return _ns(front_left=0.0, front_right=0.0, rear_left=0.0, rear_right=0.0)


def _skeleton(topic: str, stamp: Any, frame_id: str) -> SimpleNamespace:
    """A fresh stand-in of the simulator's message on ``topic`` with the fields sim_io fills."""
    if topic == topics.CLOCK:
        return _ns(clock=stamp)
    header = _header(stamp, frame_id)
    if topic in (topics.PATH_MEASUREMENT, topics.GROUND_TRUTH_PATH_MEASUREMENT):
        return _ns(header=header)
    if topic == topics.IMU:
        return _ns(header=header, orientation=_ns(x=0.0, y=0.0, z=0.0, w=1.0),
                   angular_velocity=_ns(x=0.0, y=0.0, z=0.0),
                   linear_acceleration=_ns(x=0.0, y=0.0, z=0.0))
    if topic in (topics.SENSED_ODOM, topics.GROUND_TRUTH_ODOM):
        pose = _ns(position=_ns(x=0.0, y=0.0, z=0.0), orientation=_ns(x=0.0, y=0.0, z=0.0, w=1.0))
        twist = _ns(linear=_ns(x=0.0, y=0.0, z=0.0), angular=_ns(x=0.0, y=0.0, z=0.0))
        return _ns(header=header, child_frame_id='base_link', pose=_ns(pose=pose),
                   twist=_ns(twist=twist))
    if topic == topics.ACTUATOR_STATE:
        return _ns(header=header, wheel_speed=_wheels(), applied_torque=_wheels())
    raise ValueError(f'no stand-in for {topic}')


def sensor_messages(out: StepOutputs, ground_truth: bool = True) -> dict[str, SimpleNamespace]:
    """The simulator node's messages of one sample, by topic: stand-ins filled by the same
    code as the node's messages (:func:`vehicle_sim.sim_io.fill_sample`).

    ``ground_truth=False`` leaves out what no stage reads (clock, ground-truth projection and
    odometry): a run that does not record them (record=False) skips building them.
    """
    stamp = time_stamp(out.t)
    msgs = {topic: _skeleton(topic, stamp, frame) for topic, frame in sim_io.SAMPLE_TOPICS
            if ground_truth or topic in sim_io.SENSOR_TOPICS}
    return sim_io.fill_sample(msgs, out, stamp)


def _pose_stamped() -> SimpleNamespace:
    return _ns(header=_ns(stamp=None, frame_id=''),
               pose=_ns(position=_ns(x=0.0, y=0.0, z=0.0), orientation=_ns(x=0.0, y=0.0, z=0.0, w=1.0)))


#: (the path's knots, t) -> its reference path message: a campaign runs each base scenario's
#: path many times, and building the 3,000-4,000 poses cost 20-70 ms a run
_ROUTES: dict[tuple, SimpleNamespace] = {}


def reference_path_message(path: Any, t: float = 0.0) -> SimpleNamespace:
    """The simulator node's /reference/path (published once, at the start): a nav_msgs/Path
    stand-in filled by the same code (:func:`vehicle_sim.sim_io.fill_reference_path`); the
    same one for every run of a built-in path (stand-ins are not changed once made)."""
    knots = path.knots()
    key = (knots.x.tobytes(), knots.y.tobytes(), knots.heading.tobytes(), t)
    if key in _ROUTES:
        return _ROUTES[key]
    msg = _ns(header=_ns(stamp=time_stamp(t), frame_id=''), poses=[])
    msg = sim_io.fill_reference_path(msg, path, _pose_stamped)
    if len(_ROUTES) >= 16:
        _ROUTES.clear()
    _ROUTES[key] = msg
    return msg


def _fault_event(spec: Any, active: bool, t: float) -> SimpleNamespace:
    """SimulatorNode._publish_fault_event."""
    return _ns(header=_header(time_stamp(t), ''), kind=spec.kind, target=spec.target,
               magnitude=float(spec.magnitude), frequency=float(spec.frequency_hz),
               active=active, onset=time_stamp(spec.onset_s),
               end=time_stamp(spec.end_s) if spec.end_s is not None else time_stamp(0.0))


# --- the stages: the nodes' own specs, executed without ROS ---------------------------------

def _stand_in(stamp: Any, frame_id: str, fields: Mapping[str, Any]) -> SimpleNamespace:
    """A message stand-in of a stage's output fields (nested dicts become stand-ins too), with
    the header the node sets."""
    return _ns(header=_header(stamp, frame_id),
               **{k: _ns(**v) if type(v) is dict else v for k, v in fields.items()})


def _restamped(msg: Any, stamp: Any) -> Any:
    out = copy.copy(msg)
    out.header = _header(stamp, msg.header.frame_id)
    return out


class HeadlessStage:
    """One stage spec run as its node runs it: ``run(stamp, bus, previous)`` returns its
    outputs (topic -> stand-in) for period k; ``bus`` holds the messages of t_k published so
    far, ``previous`` those of t_k-1. As ``StageNode._run``: an input field outside its
    physical range (:mod:`ftc_common.plausibility`, NaN included), InvalidInput from the step
    or any other exception of the step holds the last outputs (restamped; the spec's initial
    ones before the first valid period), as ``StageNode.hold`` does. Counters as the node's:
    ``invalid`` (refused values, one per field), ``exceptions``; ``exceptions`` also keeps
    each distinct message with its count and ``first_traceback`` the first one's traceback:
    a hold that hides an exception is a crash of the run, not a success
    (``HeadlessRun.stage_exceptions``)."""

    def __init__(self, spec: StageSpec, p: dict) -> None:
        from ftc_common import plausibility

        self.spec, self.p = spec, p
        self.name = spec.name
        self._checks = plausibility.compile_checks(spec, p)
        self.algorithm = spec.build(p)
        self.current = spec.current(p)
        self.previous = spec.previous(p)
        self.latched = spec.latched(p)
        self.last: Optional[dict[str, Any]] = None
        self.counters = {'steps': 0, 'held': 0, 'invalid': 0, 'exceptions': 0}
        #: distinct exception message -> times seen; the first one's traceback
        self.exceptions: dict[str, int] = {}
        self.first_traceback = ''
        #: the refused values of the last held period (plausibility.Violation list)
        self.rejected: list = []

    def run(self, stamp: Any, bus: dict, previous: dict) -> dict[str, Any]:
        from ftc_common.plausibility import violations

        spec = self.spec
        try:
            inputs = {i.key: bus[i.topic] for i in self.current}
            for i in self.latched:
                inputs[i.key] = bus[i.topic]
        except KeyError:
            missing = [i.topic for i in (*self.current, *self.latched) if i.topic not in bus]
            raise RuntimeError(f'{self.name}: inputs {missing} not published before it') from None
        for i in self.previous:
            inputs[i.key] = previous.get(i.topic)
        bad = violations(self._checks, inputs)
        try:
            if bad:
                self.rejected = bad
                self.counters['invalid'] += len(bad)
                raise InvalidInput('implausible input')
            try:
                fields = spec.step(self.algorithm, self.p, inputs)
                out = {o.topic: _stand_in(stamp, o.frame_id, fields[o.key]) for o in spec.outputs}
            except InvalidInput:
                self.counters['invalid'] += 1
                raise
            except Exception as err:   # noqa: BLE001 - as StageNode: held, and recorded
                self._on_exception(err)
                raise InvalidInput(f'exception in the step: {type(err).__name__}: {err}') from err
            self.counters['steps'] += 1
        except InvalidInput as err:
            self.counters['held'] += 1
            if self.last is not None:
                out = {topic: _restamped(msg, stamp) for topic, msg in self.last.items()}
            elif spec.initial is not None:
                initial = spec.initial(self.p)
                out = {o.topic: _stand_in(stamp, o.frame_id, initial[o.key]) for o in spec.outputs}
            else:
                raise RuntimeError(f'{self.name}: invalid first input, nothing to hold '
                                   f'(the graph would stall here): {err}') from err.__cause__
        self.last = out
        return out

    def _on_exception(self, err: Exception) -> None:
        import traceback

        self.counters['exceptions'] += 1
        text = f'{type(err).__name__}: {err}'
        self.exceptions[text] = self.exceptions.get(text, 0) + 1
        if not self.first_traceback:
            self.first_traceback = ''.join(traceback.format_exception(type(err), err, err.__traceback__))

    def exception_record(self) -> dict[str, Any]:
        """``{'count', 'messages' (distinct message -> count), 'traceback' (the first)}``."""
        return {'count': self.counters['exceptions'], 'messages': dict(self.exceptions),
                'traceback': self.first_traceback}


def _apply_commands(inputs: PlantInputs, bus: dict) -> None:
    """The simulator node's command callbacks (sim_io.apply_command): finite commands
    replace the held ones. The controllers' commands go to the plant directly: the graph's
    command gate passes every command of a complete period on unchanged (it acts only when
    commands go missing, which the headless loop never lets happen)."""
    for topic in sim_io.CONTROLLER_COMMAND_TOPICS:
        msg = bus.get(topic)
        if msg is not None:
            sim_io.apply_command(inputs, topic, msg)


# --- parameters -----------------------------------------------------------------------------

def _all_nodes() -> dict[str, Any]:
    """Every node spec of every configuration, by name."""
    return {spec.name: spec for cfg in graph_configurations.CONFIGURATIONS.values()
            for spec in cfg.nodes}


def _checked_overrides(overrides: Optional[Mapping[str, Mapping[str, Any]]]) -> dict[str, dict]:
    specs = _all_nodes()
    out: dict[str, dict] = {}
    for key, values in dict(overrides or {}).items():
        name = ALIASES.get(key, key)
        if name not in specs:
            raise ValueError(f"overrides: unknown node {key!r}; allowed: "
                             f"{', '.join(sorted(specs))} (aliases {', '.join(sorted(ALIASES))})")
        spec = specs[name]
        known = set(config_defaults(spec.package, spec.config_file, spec.name)) - {'use_sim_time'}
        unknown = sorted(set(values or {}) - known)
        if unknown:
            raise ValueError(f"overrides['{key}']: unknown parameter(s) {', '.join(unknown)} of "
                             f"{name}; allowed: {', '.join(sorted(known))}")
        out.setdefault(name, {}).update(
            {k: list(v) if isinstance(v, (tuple, np.ndarray)) else v for k, v in values.items()})
    return out


def node_params(scenario: Scenario, configuration: str,
                overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                params_dir: Optional[Path] = None) -> dict[str, dict]:
    """
    Each node's parameters for ``configuration`` on ``scenario``: what the graph's nodes get.

    The launcher's own parameter files (:func:`ftc_tools.launcher.write_params`, written to
    ``params_dir``, by default a temporary directory, so a vehicle with overrides is a file
    that only lives as long as it), read back, then ``overrides`` (node name or
    :data:`ALIASES` key -> parameters). Returns node name -> parameters (no use_sim_time).
    """
    from ftc_tools.launcher import write_params

    config = graph_configurations.configuration(configuration)
    extra = _checked_overrides(overrides)

    def read(directory: Path) -> dict[str, dict]:
        files = write_params(directory, scenario, config, directory / 'bag')
        out = {}
        for spec in config.nodes:
            # the stage's own parameters (the headless loop is lockstep: no execution ones)
            p = without_execution(read_ros_parameters(files[spec.name], spec.name))
            p.pop('use_sim_time', None)
            p.update(extra.get(spec.name, {}))
            out[spec.name] = p
        return out

    if params_dir is not None:
        return read(Path(params_dir))
    with tempfile.TemporaryDirectory(prefix='ftc_headless_') as tmp:
        return read(Path(tmp))


# --- the run --------------------------------------------------------------------------------

#: What the simulator publishes each sample that a stage may read.
SIMULATOR_TOPICS = sim_io.SENSOR_TOPICS


def _stages(config: Any, params: Mapping[str, dict]) -> list[HeadlessStage]:
    """The configuration's stages in the graph's dependency order (by the topics they read
    and write, :func:`ftc_common.stage_spec.order_stages`)."""
    specs = [stage_spec(node.name) for node in config.nodes]
    ordered = order_stages(specs, params, set(SIMULATOR_TOPICS))
    return [HeadlessStage(spec, params[spec.name]) for spec in ordered]


class MemoryRun(RecordedRun):
    """What the run's bag would hold, in memory: a run_metrics.RecordedRun without the bag."""

    def __init__(self, rows: Mapping[str, Mapping[float, Any]], fault_events: list) -> None:
        self.rows = defaultdict(dict, {k: dict(v) for k, v in rows.items()})
        self.fault_events = list(fault_events)
        self.t = np.array(sorted(self.rows[topics.GROUND_TRUTH_PATH_MEASUREMENT]))


def graph_metrics(run: MemoryRun, scenario: Scenario, configuration: str,
                  wall_time_s: Optional[float]) -> dict:
    """metrics.json of the run: the same function metrics_from_bag uses, on the in-memory run."""
    from ftc_tools.run_metrics import metrics_from_run

    return metrics_from_run(run, scenario, configuration, wall_time_s)


#: metrics that depend on the wall clock, not on the run
#: metrics about the machine and the middleware, not the drive (a graph run's only: timing)
WALL_CLOCK_METRICS = ('wall_time_s', 'real_time_factor', 'timing')


@dataclass
class HeadlessRun:
    """
    One headless run: per-sample series (n + 1 samples, k = 0..n, t_k = k*period, the last
    one answered but not integrated, as in the graph's bag) and the graph's metrics.

    Truth (for metrics): ``lateral_offset`` e [m], ``heading_error`` psi [rad] (true pose
    projected on the path), ``sideslip`` beta [rad], ``yaw_rate`` [rad/s], ``vx`` [m/s],
    ``curvature`` rho [1/m] at the true projection, ``reference_yaw_rate`` = vx*rho [rad/s].
    Estimates (NaN without the seed-000 chain): ``x_hat`` (n+1, 4) [beta, gamma, psi, e],
    ``g_hat`` (n+1, 4) (units of x_dot; as computed, also for no_ftc where the SMC gets 0).
    Commands computed at t_k and held over [t_k, t_k+1]: ``front_steer_cmd`` [rad],
    ``yaw_moment_cmd`` DeltaMz [N m] (NaN without the SMC), ``yaw_moment_achieved`` Bx*Fx
    of the allocator [N m] and ``kf`` [-] (NaN without it), ``wheel_torque_cmd`` (n+1, 4)
    [N m]; rear steering (NaN without it): ``rear_steer_active`` (1/0), ``rear_steer_ref``
    d_r_des [rad], ``rear_steer_torque`` U_r [N m]; monitor (NaN without it): ``alarm`` (1/0).
    Plant at t_k: ``front_steer_angle``, ``rear_steer_angle`` [rad] (actual road-wheel
    angles), ``x``, ``y`` [m] the CG in the map frame, ``applied_torque`` (n+1, 4) [N m]
    (delivered by the motors).
    Injected fault effect at t_k: ``fault_yaw_moment`` [N m] (additive yaw moment of
    dynamic_input faults; its design-model image is g[1] = M_d/Iz), ``fault_steer_error``
    [rad] = angle the front servo tracks after the fault minus the command it received.
    What the stages saw (the simulator's sensed messages, noise included): ``sensed_*``
    lateral offset [m], heading error [rad], IMU yaw rate [rad/s], speed [m/s], curvature
    [1/m] of the sensed path projection, ``sensed_position`` (n+1, 2) GNSS x, y [m];
    ``output_error`` (n+1, 3) the observer's y - C x_hat (NaN without it);
    ``sensed_front_steer`` [rad] and ``reported_torque`` (n+1, 4) [N m]: the actuator
    state's front road-wheel angle (sensor noise included) and motor torques.
    ``metrics``: :func:`graph_metrics` (the graph's metrics.json; empty, with the reason in
    ``notes``, when they cannot be computed, e.g. a run shorter than the 0.5 s lag search
    of the estimate metrics, on which metrics_from_bag fails too); ``recorded``: the
    in-memory bag (None with record=False); ``params``: node name -> parameters; ``alarm_time_s``/``alarm_source``:
    the monitor's (None/'' without alarm or monitor).
    """

    scenario: Scenario
    configuration: str
    params: dict[str, dict]
    t: FloatArray
    lateral_offset: FloatArray
    heading_error: FloatArray
    sideslip: FloatArray
    yaw_rate: FloatArray
    vx: FloatArray
    curvature: FloatArray
    reference_yaw_rate: FloatArray
    x_hat: FloatArray
    g_hat: FloatArray
    front_steer_cmd: FloatArray
    yaw_moment_cmd: FloatArray
    yaw_moment_achieved: FloatArray
    wheel_torque_cmd: FloatArray
    kf: FloatArray
    rear_steer_active: FloatArray
    rear_steer_ref: FloatArray
    rear_steer_torque: FloatArray
    alarm: FloatArray
    front_steer_angle: FloatArray
    rear_steer_angle: FloatArray
    x: FloatArray
    y: FloatArray
    applied_torque: FloatArray
    fault_yaw_moment: FloatArray
    fault_steer_error: FloatArray
    sensed_lateral_offset: FloatArray
    sensed_heading_error: FloatArray
    sensed_yaw_rate: FloatArray
    sensed_speed: FloatArray
    sensed_curvature: FloatArray
    sensed_position: FloatArray
    output_error: FloatArray
    sensed_front_steer: FloatArray
    reported_torque: FloatArray
    recorded: Optional[MemoryRun]
    metrics: dict
    alarm_time_s: Optional[float] = None
    alarm_source: str = ''
    wall_time_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    #: which loop computed the run: 'generic' (HeadlessStage per stage) or 'fused'
    #: (ftc_tools.fused_loop)
    loop: str = 'generic'
    #: node -> HeadlessStage.exception_record() of every stage whose step raised (held its
    #: output on an exception): such a run counts as crashed (campaigns record it so). Set
    #: on the instance by run_headless; a class-level empty default, not a dataclass field
    #: (the fields are the run's series and its description)
    stage_exceptions: ClassVar[Mapping[str, dict]] = MappingProxyType({})

    @property
    def period(self) -> float:
        return self.scenario.control_period_s

    @property
    def fault_onset_s(self) -> Optional[float]:
        """Earliest fault onset of the scenario [s] (None if fault-free)."""
        onsets = [f.onset_s for f in self.scenario.faults]
        return min(onsets) if onsets else None

    @property
    def beta_hat(self) -> FloatArray:
        return self.x_hat[:, 0]

    @property
    def iz(self) -> float:
        return float(load_vehicle_params(self.scenario.vehicle, self.scenario.vehicle_overrides).Iz)


def run_headless(scenario_name_or_path: str | Scenario, configuration: str,
                 overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 duration_s: Optional[float] = None, record: bool = True,
                 params: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 fused: bool = True) -> HeadlessRun:
    """
    Run one scenario with one configuration headlessly (module docstring for the loop).

    :param scenario_name_or_path: shipped scenario name, YAML path or a loaded Scenario
    :param configuration: a name of :data:`CONFIGURATIONS`
    :param overrides: node parameters per node name or alias (see :func:`node_params`)
    :param duration_s: stop earlier than the scenario's duration (short test runs): the
        samples 0..round(duration_s/period) are computed, as for the scenario cut there
    :param record: keep every published message (``recorded``) and compute the graph's
        ``metrics``; False (campaigns) keeps the per-sample series only: ``recorded`` is None,
        ``metrics`` empty, and the loop runs faster (it skips the messages
        only a recording keeps: clock, ground truth, the allocator's per-wheel forces and
        loads as WheelValues)
    :param params: node name -> parameters, as :func:`node_params` returns them for this
        scenario's vehicle, road and configuration (campaigns reuse one set for many fault
        variants of a scenario); default: computed here. ``overrides`` must then be None
    :param fused: without a recording, run passive_ftc and no_ftc in the compiled period
        loop (:mod:`ftc_tools.fused_loop`: the same kernels, series equal to the generic
        loop's; a run that is not a normal one falls back to the generic loop); False: always
        the generic loop
    """
    scenario = scenario_name_or_path if isinstance(scenario_name_or_path, Scenario) \
        else load_scenario(scenario_name_or_path)
    if configuration not in CONFIGURATIONS:
        raise ValueError(f'configuration {configuration!r} is not allowed; allowed: '
                         f'{", ".join(CONFIGURATIONS)}')
    config = graph_configurations.configuration(configuration)
    params_given = params is not None
    if params is not None:
        if overrides:
            raise ValueError('run_headless: give overrides or params, not both')
        params = {name: dict(values) for name, values in params.items()}
        stages = _stages(config, params)
    else:
        with tempfile.TemporaryDirectory(prefix='ftc_headless_') as tmp:
            params = node_params(scenario, configuration, overrides, Path(tmp))
            # built while the parameter files (e.g. a merged vehicle YAML) exist
            stages = _stages(config, params)
    sim = Simulation(scenario, project_sensed=False)     # the path tracker projects
    period = scenario.control_period_s
    n = sim.n_steps if duration_s is None else min(sim.n_steps, int(round(duration_s / period)))
    if not record and fused and fused_loop.supported(configuration, stages):
        start = time.perf_counter()
        table = fused_loop.run(sim, stages, n, reference_path_message(sim.path, 0.0))
        if table is not None:
            series = _table_series(table[0])
            return HeadlessRun(
                scenario=scenario, configuration=configuration, params=params,
                reference_yaw_rate=series['vx'] * series['curvature'], recorded=None,
                metrics={}, wall_time_s=time.perf_counter() - start, notes=[], loop='fused',
                **series)
        # not a normal run (a stage would hold, a kernel refused a value): the generic loop
        # runs it from the start, with fresh stages and plant
        return run_headless(scenario, configuration, duration_s=duration_s, record=False,
                            params=params if params_given else None,
                            overrides=None if params_given else overrides, fused=False)

    rows: dict[str, dict[float, Any]] = defaultdict(dict)
    events = [_fault_event(spec, False, sim.t) for spec in scenario.faults]
    samples: list[float] = []              # _sample() of k = 0..n, flat

    inputs = PlantInputs()
    previous: dict[str, Any] = {}          # the outputs of period k-1 ("previous" inputs)
    last_steer = 0.0                       # front command the plant held over [t_k-1, t_k]
    # published once, before the first sample (transient local), read by the stages every period
    latched = {topics.REFERENCE_PATH: reference_path_message(sim.path, sim.t)}
    if record:
        rows[topics.REFERENCE_PATH][sim.t] = latched[topics.REFERENCE_PATH]
    imu_topic = topics.IMU
    start = time.perf_counter()
    for k in range(n + 1):
        out = sim.outputs()
        # without a recording, the messages nothing reads (clock, ground truth) are not built
        bus = sensor_messages(out, ground_truth=record)
        stamp = bus[imu_topic].header.stamp
        bus.update(latched)
        for stage in stages:
            bus.update(stage.run(stamp, bus, previous))
        if record:
            for topic, msg in bus.items():
                if topic not in latched:
                    rows[topic][seconds(msg.header.stamp) if topic != topics.CLOCK else out.t] = msg
        _sample(samples, k, out, bus, last_steer)
        previous = bus
        if k < n:
            _apply_commands(inputs, bus)
            last_steer = inputs.front_steer
            for transition in sim.step(inputs):
                events.append(_fault_event(transition.spec, transition.active, sim.t))
    series = _series(samples, n + 1)
    wall = time.perf_counter() - start
    rows.pop(topics.CLOCK, None)
    recorded = MemoryRun(rows, events) if record else None
    mon_out = next((s.algorithm.output for s in stages
                    if isinstance(s.algorithm, (MonitorStage, LearnedMonitorStage))), None)
    notes = []
    metrics: dict = {}
    if recorded is not None:
        try:
            metrics = graph_metrics(recorded, scenario, configuration, wall)
        except ValueError as err:   # e.g. a run too short for the lag search of the estimate metrics
            notes.append(f'graph metrics not computed: {err}')
    result = HeadlessRun(
        scenario=scenario, configuration=configuration, params=params,
        reference_yaw_rate=series['vx'] * series['curvature'], recorded=recorded,
        metrics=metrics, alarm_time_s=None if mon_out is None else mon_out.alarm_time,
        alarm_source='' if mon_out is None else mon_out.alarm_source,
        wall_time_s=wall, notes=notes, **series)
    result.stage_exceptions = {s.name: s.exception_record() for s in stages if s.counters['exceptions']}
    return result


_NAN = math.nan
_NAN3 = (_NAN,) * 3
_NAN4 = (_NAN,) * 4
_NAN7 = (_NAN,) * 7


def _sample(samples: list, k: int, out: StepOutputs, bus: dict, last_steer: float) -> None:
    """Append sample k's values (SERIES_COLUMNS order; NaN where the configuration has no
    such output) to ``samples``."""
    truth, true = out.truth, out.true
    path, act = bus[topics.PATH_MEASUREMENT], bus[topics.ACTUATOR_STATE]
    meas = out.measurement      # the sensed odometry's position (also when it is not built)
    add = samples.append
    extend = samples.extend
    extend((out.t, true.lateral_offset, true.heading_error, truth.sideslip, truth.yaw_rate,
            truth.vx, true.curvature, truth.front_steer_angle, truth.rear_steer_angle,
            truth.x, truth.y))
    extend(truth.applied_torque.tolist())
    # servo target after the fault vs the command held over the last period (k = 0: none)
    extend((truth.yaw_moment_disturbance,
            (truth.front_steer_applied - last_steer) if k else 0.0,
            path.lateral_offset, path.heading_error, path.longitudinal_speed, path.curvature,
            bus[topics.IMU].angular_velocity.z, meas.x, meas.y, act.front_steer_angle))
    extend(wheel_tuple(act.applied_torque))
    s = bus.get(topics.STATE_ESTIMATE)
    if s is not None:
        extend((s.sideslip, s.yaw_rate, s.heading_error, s.lateral_offset))
        output_error = s.output_error
        if len(output_error) != 3:
            raise ValueError(f'output_error needs 3 entries, got {len(output_error)}')
        extend(output_error)
    else:
        extend(_NAN7)
    fault = bus.get(topics.FAULT_ESTIMATE)
    if fault is not None:
        g_hat = fault.g_hat
        if len(g_hat) != 4:
            raise ValueError(f'g_hat needs 4 entries, got {len(g_hat)}')
        extend(g_hat)
    else:
        extend(_NAN4)
    upper = bus.get(topics.UPPER_COMMAND)
    add(upper.yaw_moment if upper is not None else _NAN)
    add(bus[topics.FRONT_STEER_CMD].angle)
    torques = bus[topics.WHEEL_TORQUE_CMD]
    extend(wheel_tuple(torques.torque))
    if hasattr(torques, 'kf'):
        extend((torques.kf, torques.yaw_moment_achieved))
    else:
        extend((_NAN, _NAN))
    r = bus.get(topics.REAR_STEER_CMD)
    if r is not None:
        extend((float(r.active), r.reference_angle, r.actuator_torque))
    else:
        extend(_NAN3)
    status = bus.get(topics.MONITOR_STATUS)
    add(float(status.alarm) if status is not None else _NAN)


def _series(samples: list, n_samples: int) -> dict[str, FloatArray]:
    """HeadlessRun's series (name -> (n,) or (n, columns) array) of the flat samples."""
    if len(samples) != n_samples * WIDTH:
        raise RuntimeError(f'{len(samples)} sample values, expected {n_samples} x {WIDTH}')
    return _table_series(np.array(samples, dtype=float).reshape(n_samples, WIDTH))


def _table_series(table: FloatArray) -> dict[str, FloatArray]:
    """HeadlessRun's series of a (n, WIDTH) table in SERIES_COLUMNS order."""
    series = {}
    col = 0
    for name, width in SERIES_COLUMNS:
        block = table[:, col] if width == 1 else table[:, col:col + width]
        series[name] = np.ascontiguousarray(block)
        col += width
    return series


# --- acceptance metrics ------------------------------------------------------------------

def _deg(x: float) -> float:
    return math.degrees(x)


#: monitor / rear-steer figures taken over from the graph's metrics
MONITOR_KEYS = ('first_alarm_time_s', 'detection_delay_s', 'max_abs_rear_steer_deg',
                'rear_steer_rate_rms_rad_s', 'false_alarm', 'left_lane_time_s')


def acceptance_metrics(run: HeadlessRun, lag_window_s: float = 0.5) -> dict[str, Optional[float]]:
    """
    Acceptance figures of one run (angles in deg, None where not applicable).

    max_abs_e_m, heading_min_deg / heading_max_deg, max_abs_sideslip_deg (truth);
    sideslip_rms_err_deg and sideslip_lag_s (beta_hat vs the true sideslip over the whole
    run, estimation_metrics.rms_error / estimate_lag_s within +-lag_window_s;
    sideslip_lag_at_edge = 1.0 when the best shift is at the edge of that window, i.e. the
    estimate has no correlation peak with the truth and the lag means nothing);
    g_corr: correlation of g_hat[1] with the injected yaw-moment disturbance / Iz from the
    fault onset on (dynamic_input faults only);
    max_abs_steer_deg (command), max_abs_yaw_moment_nm (SMC DeltaMz command),
    max_abs_torque_nm (wheel torque command); final_abs_e_m (|e| at the end);
    and from the graph's metrics (:func:`graph_metrics`): first_alarm_time_s,
    detection_delay_s (alarm - first onset), max_abs_rear_steer_deg (actual rear angle),
    rear_steer_rate_rms_rad_s (rear angle rate RMS while rear steering is active),
    false_alarm (an alarm on a fault-free scenario), left_lane_time_s (None: never).
    """
    from ftc_observer.estimation_metrics import correlation, estimate_lag_s, rms_error

    m: dict[str, Optional[float]] = {
        'max_abs_e_m': float(np.max(np.abs(run.lateral_offset))),
        'final_abs_e_m': float(abs(run.lateral_offset[-1])),
        'heading_min_deg': _deg(float(np.min(run.heading_error))),
        'heading_max_deg': _deg(float(np.max(run.heading_error))),
        'max_abs_sideslip_deg': _deg(float(np.max(np.abs(run.sideslip)))),
        'sideslip_rms_err_deg': None, 'sideslip_lag_s': None, 'sideslip_lag_at_edge': None,
        'g_corr': None,
        'max_abs_steer_deg': _deg(float(np.max(np.abs(run.front_steer_cmd)))),
        'max_abs_yaw_moment_nm': None,
        'max_abs_torque_nm': float(np.max(np.abs(run.wheel_torque_cmd))),
    }
    beta_hat = run.beta_hat
    if np.all(np.isfinite(beta_hat)):
        m['sideslip_rms_err_deg'] = _deg(rms_error(beta_hat, run.sideslip))
        try:
            lag = estimate_lag_s(run.t, beta_hat, run.sideslip, lag_window_s)
            m['sideslip_lag_s'] = lag
            m['sideslip_lag_at_edge'] = float(abs(lag) >= lag_window_s - 0.5 * run.period)
        except ValueError:
            pass
    if np.all(np.isfinite(run.yaw_moment_cmd)):
        m['max_abs_yaw_moment_nm'] = float(np.max(np.abs(run.yaw_moment_cmd)))
    onset = run.fault_onset_s
    md = run.fault_yaw_moment
    if onset is not None and np.all(np.isfinite(run.g_hat)) and np.any(md != 0.0):
        sel = run.t >= onset
        try:
            m['g_corr'] = correlation(run.g_hat[sel, 1], md[sel] / run.iz)
        except ValueError:
            pass
    for key in MONITOR_KEYS:
        m[key] = run.metrics.get(key)
    return m


#: (key, column header, format) of the printed matrix.
COLUMNS = (('max_abs_e_m', 'max|e| m', '{:.3f}'),
           ('heading_min_deg', 'psi min', '{:.2f}'),
           ('heading_max_deg', 'psi max', '{:.2f}'),
           ('max_abs_sideslip_deg', 'max|beta|', '{:.2f}'),
           ('sideslip_rms_err_deg', 'beta rms', '{:.3f}'),
           ('sideslip_lag_s', 'beta lag', '{:.3f}'),
           ('g_corr', 'g corr', '{:.3f}'),
           ('max_abs_steer_deg', 'max|df|', '{:.2f}'),
           ('max_abs_yaw_moment_nm', 'max|Mz|', '{:.0f}'),
           ('max_abs_torque_nm', 'max|T|', '{:.0f}'),
           ('left_lane_time_s', 'left at', '{:.2f}'),
           ('first_alarm_time_s', 'alarm s', '{:.2f}'),
           ('detection_delay_s', 'delay s', '{:.2f}'),
           ('false_alarm', 'false al', '{}'),
           ('max_abs_rear_steer_deg', 'max|dr|', '{:.2f}'),
           ('rear_steer_rate_rms_rad_s', 'dr rate', '{:.3f}'))


def format_matrix(rows: Sequence[tuple[str, str, Mapping[str, Optional[float]]]]) -> str:
    """Table of (scenario, configuration, metrics) rows; deg for angles, '-' for n/a."""
    name_w = max([len('scenario')] + [len(r[0]) for r in rows])
    conf_w = max([len('config')] + [len(r[1]) for r in rows])
    head = f"{'scenario':<{name_w}}  {'config':<{conf_w}}" + ''.join(
        f'  {h:>9}' for _, h, _ in COLUMNS)
    lines = [head, '-' * len(head)]
    for scen, conf, met in rows:
        def cell(key: str, fmt: str, met: Mapping[str, Optional[float]] = met) -> str:
            if met.get(key) is None:
                return '-'
            if isinstance(met[key], bool):
                return 'yes' if met[key] else 'no'
            mark = '*' if key == 'sideslip_lag_s' and met.get('sideslip_lag_at_edge') else ''
            return fmt.format(met[key]) + mark
        cells = ''.join(f'  {cell(k, fmt):>9}' for k, _, fmt in COLUMNS)
        lines.append(f'{scen:<{name_w}}  {conf:<{conf_w}}{cells}')
    lines.append('units: e m; psi, beta, beta rms, df, dr deg; beta lag, left at, alarm, delay s; '
                 'Mz, T N m; dr rate rad/s. beta rms/lag: observer estimate vs truth (* lag at the '
                 'search edge: no correlation peak); g corr: g_hat[1] vs M_d/Iz from onset; left '
                 'at: first |e| > lane margin; alarm: first monitor alarm, delay: alarm - onset; '
                 'false al: alarm on a fault-free scenario; max|dr|: rear road-wheel angle; '
                 'dr rate: its rate RMS while rear steering is active.')
    return '\n'.join(lines)


def metrics_matrix(scenarios: Sequence[str] = DEFAULT_SCENARIOS,
                   configurations: Sequence[str] = CONFIGURATIONS,
                   overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                   progress: bool = False,
                   config_overrides: Optional[Mapping[str, Mapping[str, Mapping[str, Any]]]] = None
                   ) -> list[tuple[str, str, dict[str, Optional[float]]]]:
    """
    Run every scenario x configuration and return (scenario, configuration, metrics).

    ``overrides`` apply to every run, ``config_overrides[configuration]`` (same shape) on top
    for the runs of that configuration.
    """
    rows = []
    for scen in scenarios:
        for conf in configurations:
            merged: dict[str, dict] = {}
            for source in (overrides or {}, (config_overrides or {}).get(conf, {})):
                for node, values in source.items():
                    merged.setdefault(ALIASES.get(node, node), {}).update(values)
            run = run_headless(scen, conf, merged or None)
            rows.append((run.scenario.name, conf, acceptance_metrics(run)))
            if progress:
                print(f'  {run.scenario.name} {conf}: {run.wall_time_s:.1f} s', file=sys.stderr)
    return rows


def parse_setting(text: str) -> tuple[Optional[str], str, str, Any]:
    """``[CONFIG:]NODE.PARAM=VALUE`` (VALUE read as YAML) -> (config or None, node, param, value)."""
    import yaml
    head, sep, value = text.partition('=')
    config, _, target = head.rpartition(':')
    node, dot, param = target.partition('.')
    if not (sep and dot and node and param) or (config and config not in CONFIGURATIONS):
        raise ValueError(f'--set {text!r}: expected [CONFIG:]NODE.PARAM=VALUE, CONFIG one of '
                         f'{", ".join(CONFIGURATIONS)}')
    return config or None, node, param, yaml.safe_load(value)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ftc_tools.headless',
        description='Headless node graph on the plant: acceptance and monitor metrics matrix.')
    parser.add_argument('--scenarios', nargs='+', default=list(DEFAULT_SCENARIOS),
                        help='scenario names or YAML paths (default: seed 000 cases 1, 2, the '
                             'seed 001 double lane change, their nofault variants, '
                             'steady_state_circle)')
    parser.add_argument('--configs', nargs='+', default=list(CONFIGURATIONS),
                        choices=CONFIGURATIONS)
    parser.add_argument('--set', action='append', default=[], metavar='[CONFIG:]NODE.PARAM=VALUE',
                        help='node parameter override (node name or alias, e.g. smc.wn=3, '
                             'combined_ftc:rear_steer_controller.K0=0.25); repeatable')
    parser.add_argument('--quiet', action='store_true', help='no per-run progress on stderr')
    args = parser.parse_args(argv)
    overrides: dict[str, dict] = {}
    per_config: dict[str, dict[str, dict]] = {}
    try:
        for text in args.set:
            config, node, param, value = parse_setting(text)
            target = overrides if config is None else per_config.setdefault(config, {})
            target.setdefault(node, {})[param] = value
        rows = metrics_matrix(args.scenarios, args.configs, overrides or None,
                              progress=not args.quiet, config_overrides=per_config)
    except ValueError as err:
        parser.error(str(err))
    print(format_matrix(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
