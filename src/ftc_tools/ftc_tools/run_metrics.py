"""A run's metrics from its bag: ground truth in, ``ftc_tools.metrics`` out.

Reading the bag (not the nodes' memory) keeps ``metrics.json`` honest: it is computed from
what was recorded, and ``scripts/ftc metrics`` recomputes it for any recorded run.

Besides the path-following figures of :mod:`ftc_tools.metrics`, it scores the estimators
(docs/equations.md 1.10, issue 4): the sideslip estimate against the true sideslip (RMS error
and lag, :mod:`ftc_observer.estimation_metrics`), the Luenberger baseline (seed 002,
docs/equations.md 3.2) replayed offline on the same recorded inputs, and the fault estimate's
yaw-rate channel g_hat[1] against the injected effect after the onset.
"""
from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ftc_common import topics
from ftc_tools.bag_io import read_bag
from ftc_tools.metrics import RunInfo, RunSeries, compute_run_metrics

#: estimate lag search range [s]: several times the paper's 0.12 s
MAX_LAG_S = 0.5


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _wheels(values) -> list[float]:
    return [values.front_left, values.front_right, values.rear_left, values.rear_right]


#: topics a recorded run's metrics are computed from (the ground truth)
REQUIRED = (topics.GROUND_TRUTH_PATH_MEASUREMENT, topics.GROUND_TRUTH_ODOM)


class RecordedRun:
    """The topics of one bag the metrics use, keyed by header stamp [s].

    With ``required`` (e.g. REQUIRED), a bag without messages on one of those topics, or
    without any message, raises BadBag; without, such a bag (a run stopped at once) gives
    empty series. An unreadable bag raises BadBag either way.
    """

    def __init__(self, bag: str | Path, required: tuple[str, ...] = ()) -> None:
        from ftc_tools.bag_io import BadBag

        self.rows: dict[str, dict[float, object]] = defaultdict(dict)
        self.fault_events = []
        wanted = {topics.GROUND_TRUTH_PATH_MEASUREMENT, topics.GROUND_TRUTH_ODOM, topics.FAULT_EVENTS,
                  topics.STATE_ESTIMATE, topics.FAULT_ESTIMATE, topics.UPPER_COMMAND,
                  topics.FRONT_STEER_CMD, topics.WHEEL_TORQUE_CMD, topics.PATH_MEASUREMENT,
                  topics.IMU, topics.ACTUATOR_STATE, topics.MONITOR_STATUS, topics.REAR_STEER_CMD,
                  topics.DIAGNOSTICS}
        #: key/values of the simulator's last status (its counters; see timing_metrics)
        self.sim_status: dict[str, str] = {}
        for topic, _, msg in read_bag(bag, wanted, needs="the metrics need the whole run",
                                      allow_empty=not required):
            if topic == topics.FAULT_EVENTS:
                self.fault_events.append(msg)
            elif topic == topics.DIAGNOSTICS:
                for status in msg.status:
                    if status.hardware_id == "vehicle_sim":
                        self.sim_status = {kv.key: kv.value for kv in status.values}
            else:
                self.rows[topic][_stamp(msg)] = msg
        absent = [t for t in required if not self.rows.get(t)]
        if absent:
            raise BadBag(f"{bag} has no {', '.join(absent)} messages, which the metrics are computed from")
        self.t = np.array(sorted(self.rows[topics.GROUND_TRUTH_PATH_MEASUREMENT]))

    def series(self, topic: str, field) -> np.ndarray:
        """``field(msg)`` of ``topic`` at every ground-truth sample (NaN where absent)."""
        rows = self.rows.get(topic, {})
        return np.array([float(field(rows[t])) if t in rows else math.nan for t in self.t])

    def has(self, topic: str) -> bool:
        return bool(self.rows.get(topic))

    @property
    def onsets(self) -> list[float]:
        return sorted({ev.onset.sec + ev.onset.nanosec * 1e-9 for ev in self.fault_events})


def series_from_bag(bag: str | Path) -> tuple[RunSeries, float | None]:
    """Ground-truth time series of a recorded run, and the earliest fault onset (None if none)."""
    run = RecordedRun(bag)
    return _truth_series(run), (run.onsets[0] if run.onsets else None)


def _truth_series(run: RecordedRun, positions: bool = False) -> RunSeries:
    """The ground-truth series; ``positions``: with the CG's map x, y from the true odometry
    (for the cone-lane check, ftc_tools.metrics)."""
    truth = topics.GROUND_TRUTH_PATH_MEASUREMENT
    odom = topics.GROUND_TRUTH_ODOM
    vx = run.series(truth, lambda m: m.longitudinal_speed)
    x = run.series(odom, lambda m: m.pose.pose.position.x) if positions else None
    y = run.series(odom, lambda m: m.pose.pose.position.y) if positions else None
    return RunSeries(t=run.t, lateral_offset=run.series(truth, lambda m: m.lateral_offset),
                     heading_error=run.series(truth, lambda m: m.heading_error),
                     sideslip=run.series(odom, lambda m: math.atan2(m.twist.twist.linear.y,
                                                                    m.twist.twist.linear.x)),
                     yaw_rate=run.series(odom, lambda m: m.twist.twist.angular.z),
                     reference_yaw_rate=vx * run.series(truth, lambda m: m.curvature), x=x, y=y)


def metrics_from_bag(bag: str | Path, scenario, configuration: str, wall_time_s: float | None,
                     required: tuple[str, ...] = ()) -> dict:
    """metrics.json content for a run of ``scenario`` recorded in ``bag`` (``required``: see RecordedRun)."""
    return metrics_from_run(RecordedRun(bag, required), scenario, configuration, wall_time_s)


def metrics_from_run(run, scenario, configuration: str, wall_time_s: float | None) -> dict:
    """metrics.json content from a run's recorded topics (a RecordedRun, or the headless
    runner's in-memory equivalent with the same ``rows``, ``fault_events``, ``t``).

    On a path with cone lanes (the ISO 3888-1 track) the road-exit check follows the cones
    where they cover the car's x (ftc_tools.metrics module docstring, docs/equations.md 2.8)."""
    from ftc_common.paths import cone_lanes
    from ftc_common.vehicle import load_vehicle_params

    vehicle = load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides)
    lanes = cone_lanes(scenario.make_path())
    info = RunInfo(scenario=scenario.name, configuration=configuration, seed=scenario.seed,
                   lane_width_m=scenario.lane_width_m, vehicle_width_m=float(vehicle.width),
                   fault_onset_s=run.onsets[0] if run.onsets else None, wall_time_s=wall_time_s,
                   cone_lanes=lanes)
    truth = _truth_series(run, positions=bool(lanes))
    metrics = compute_run_metrics(truth, info)
    metrics.update(command_metrics(run))
    metrics.update(estimate_metrics(run, truth, vehicle, scenario))
    metrics.update(monitor_metrics(run, bool(scenario.faults)))
    timing = timing_metrics(getattr(run, "sim_status", {}))
    if timing:
        metrics["timing"] = timing
    metrics["scenario_file"] = str(scenario.source)
    steps = np.diff(run.t)
    metrics["missing_samples"] = int(round(float(np.sum(steps) / np.median(steps)) - steps.size)) \
        if steps.size else 0
    return metrics


#: the simulator's counters that say how the loop kept time (simulator_node module doc)
TIMING_COUNTERS = ("timeouts", "late_commands", "missed_periods", "nan_commands")


def timing_metrics(sim_status: dict[str, str]) -> dict:
    """How the graph kept time, from the simulator's last status: its mode, its counters and
    (realtime) each command's latency from its sample's publication to its arrival [ms].
    Empty for a run without a simulator status (the headless runner's)."""
    if not sim_status:
        return {}
    out: dict = {"mode": sim_status.get("mode", "lockstep")}
    for key in TIMING_COUNTERS:
        if key in sim_status:
            out[key] = int(sim_status[key])
    latency = {}
    for key, value in sim_status.items():
        if key.startswith("latency_ms_"):
            median, p99, peak, count = value.split()
            latency[key[len("latency_ms_"):]] = {"median": float(median), "p99": float(p99),
                                                 "max": float(peak), "count": int(count)}
    if latency:
        out["latency_ms"] = latency
    return out


def _max_abs(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.max(np.abs(values))) if values.size else None


def command_metrics(run: RecordedRun) -> dict:
    """Largest commands: front steer [deg], external yaw moment [N m], wheel torque [N m]."""
    steer = run.series(topics.FRONT_STEER_CMD, lambda m: m.angle)
    moment = run.series(topics.UPPER_COMMAND, lambda m: m.yaw_moment)
    torques = np.array([_wheels(m.torque) for m in run.rows.get(topics.WHEEL_TORQUE_CMD, {}).values()])
    deg = _max_abs(steer)
    return {
        "max_abs_front_steer_deg": None if deg is None else math.degrees(deg),
        "max_abs_yaw_moment_nm": _max_abs(moment),
        "max_abs_wheel_torque_nm": _max_abs(torques.reshape(-1)) if torques.size else None,
    }


def monitor_metrics(run: RecordedRun, has_fault: bool) -> dict:
    """Seed 001 monitor and rear-steer figures: first alarm, detection delay (alarm minus the
    first fault onset), time with rear steering active, largest rear angle [deg], the rear
    angle's rate RMS after activation [rad/s] (chatter), and whether a fault-free run alarmed."""
    status = run.rows.get(topics.MONITOR_STATUS, {})
    alarm_times = sorted(t for t, m in status.items() if m.alarm)
    first = alarm_times[0] if alarm_times else None
    onset = run.onsets[0] if run.onsets else None
    rear = run.series(topics.ACTUATOR_STATE, lambda m: m.rear_steer_angle)
    rate = run.series(topics.ACTUATOR_STATE, lambda m: m.rear_steer_rate)
    active = run.series(topics.REAR_STEER_CMD, lambda m: float(m.active))
    on = active > 0.5
    period = float(np.median(np.diff(run.t))) if run.t.size > 1 else 0.0
    rate_rms = float(np.sqrt(np.mean(rate[on] ** 2))) if on.any() else None
    deg = _max_abs(rear)
    return {
        "first_alarm_time_s": first,
        "detection_delay_s": None if first is None or onset is None else first - onset,
        "rear_steer_active_time_s": float(on.sum() * period) if status else None,
        "max_abs_rear_steer_deg": None if deg is None else math.degrees(deg),
        "rear_steer_rate_rms_rad_s": rate_rms,
        "false_alarm": (first is not None and not has_fault) if status else None,
    }


def estimate_metrics(run: RecordedRun, truth: RunSeries, vehicle, scenario) -> dict:
    """Sideslip-estimate RMS error and lag (observer in the loop, and the Luenberger baseline
    replayed offline), and the fault-estimate correlation after the onset."""
    from ftc_observer.estimation_metrics import correlation, estimate_lag_s, rms_error

    out: dict = {"sideslip_estimate_rms_error_deg": None, "sideslip_estimate_lag_s": None,
                 "luenberger_sideslip_rms_error_deg": None, "luenberger_sideslip_lag_s": None,
                 "fault_estimate_correlation": None}
    t, beta = truth.t, truth.sideslip

    def score(estimate: np.ndarray) -> tuple[float | None, float | None]:
        ok = np.isfinite(estimate) & np.isfinite(beta)
        if ok.sum() < 10:
            return None, None
        rms = math.degrees(rms_error(estimate[ok], beta[ok]))
        if not ok.all():
            return rms, None
        try:
            return rms, estimate_lag_s(t, estimate, beta, MAX_LAG_S)
        except ValueError:      # samples missing from the bag: the lag needs a uniform series
            return rms, None

    if run.has(topics.STATE_ESTIMATE):
        out["sideslip_estimate_rms_error_deg"], out["sideslip_estimate_lag_s"] = \
            score(run.series(topics.STATE_ESTIMATE, lambda m: m.sideslip))
    if run.has(topics.PATH_MEASUREMENT) and run.has(topics.IMU):
        baseline = replay_luenberger(run, vehicle, scenario.control_period_s)
        out["luenberger_sideslip_rms_error_deg"], out["luenberger_sideslip_lag_s"] = score(baseline)
    injected = injected_yaw_channel(run, vehicle)
    if injected is not None and run.has(topics.FAULT_ESTIMATE):
        g1 = run.series(topics.FAULT_ESTIMATE, lambda m: m.g_hat[1])
        after = (t >= run.onsets[0]) & np.isfinite(g1) & np.isfinite(injected)
        if after.sum() >= 10 and np.std(injected[after]) > 0.0:
            out["fault_estimate_correlation"] = correlation(g1[after], injected[after])
    return out


def injected_yaw_channel(run: RecordedRun, vehicle) -> np.ndarray | None:
    """The injected fault's effect in the yaw-rate channel of eq 11 [rad/s^2], per sample.

    dynamic_input: magnitude/Iz * sin(2 pi f (t - onset)) while active (exact, the plant adds
    this moment). Steering faults: b2 * (actual - commanded front angle), the yaw
    acceleration the steering error adds in the design model (b2 = Cf*lf/Iz, eq 11).
    None when the run has no fault.
    """
    if not run.fault_events:
        return None
    t = run.t
    total = np.zeros_like(t)
    steering = False
    for ev in {(e.kind, e.target, e.magnitude, e.frequency, e.onset.sec, e.onset.nanosec,
                e.end.sec, e.end.nanosec): e for e in run.fault_events}.values():
        onset = ev.onset.sec + ev.onset.nanosec * 1e-9
        end = ev.end.sec + ev.end.nanosec * 1e-9 or math.inf
        active = (t >= onset) & (t < end)
        if ev.kind == "dynamic_input":
            total += np.where(active, ev.magnitude / vehicle.Iz
                              * np.sin(2 * math.pi * ev.frequency * (t - onset)), 0.0)
        elif ev.target == "front_steer":
            steering = True
    if steering:
        actual = run.series(topics.ACTUATOR_STATE, lambda m: m.front_steer_angle)
        command = run.series(topics.FRONT_STEER_CMD, lambda m: m.angle)
        # the angle acting over [t_k, t_k+1] answers the command of t_k: compare with the
        # command one sample earlier
        command = np.concatenate(([math.nan], command[:-1]))
        total += vehicle.tyre_factor * vehicle.Cf * vehicle.lf / vehicle.Iz * (actual - command)
    return total


def replay_luenberger(run: RecordedRun, vehicle, period: float) -> np.ndarray:
    """Sideslip of the Luenberger baseline (default parameters) on the recorded inputs.

    The same inputs as the observer node: y = [IMU yaw rate, heading error, lateral offset],
    vx, rho, and the previous period's upper-layer command (zeros without an SMC).
    """
    from ftc_common.design_model import DesignParams
    from ftc_observer.luenberger import LuenbergerObserver, LuenbergerParams

    observer = LuenbergerObserver(DesignParams.from_vehicle(vehicle), LuenbergerParams(), period=period)
    path, imu = run.rows[topics.PATH_MEASUREMENT], run.rows[topics.IMU]
    cmd = run.rows.get(topics.UPPER_COMMAND, {})
    out = np.full(run.t.size, math.nan)
    u_prev = np.zeros(2)
    for i, ts in enumerate(run.t):
        if ts not in path or ts not in imu:
            continue
        p = path[ts]
        y = np.array([imu[ts].angular_velocity.z, p.heading_error, p.lateral_offset])
        out[i] = observer.step(y, p.longitudinal_speed, p.curvature, u_prev).x_hat[0]
        if ts in cmd:
            u_prev = np.array([cmd[ts].front_steer, cmd[ts].yaw_moment])
    return out


# --- the scenario and configuration of a recorded run --------------------------------------------


def scenario_from_text(text: str, source: str | Path):
    """Parse and validate scenario YAML ``text`` as if it were the file ``source``: errors name
    ``source``, ``scenario.source`` is ``source``, and a vehicle file given relative to the
    scenario resolves against ``source``'s directory (ScenarioError if it is not there)."""
    import yaml
    from vehicle_sim import scenario as sc

    try:
        data = yaml.load(text, Loader=sc._UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as err:
        raise sc.ScenarioError(str(source), "<yaml>", f"not valid YAML: {err}") from None
    # vehicle_sim.scenario parses files only; its parser is given the text and the file's name
    return sc._Parser(str(source), Path(source).expanduser().parent).scenario(data)


def _simulator_scenario_param(run_dir: Path) -> str | None:
    """The ``scenario`` parameter the run's simulator was given (DIR/params/vehicle_sim.yaml)."""
    import yaml
    try:
        data = yaml.safe_load((run_dir / "params" / "vehicle_sim.yaml").read_text())
        return str(data["vehicle_sim"]["ros__parameters"]["scenario"]) or None
    except Exception:   # noqa: BLE001 - no or another parameter file
        return None


def run_scenario(run_dir: str | Path, bag: str | Path, metrics: dict | None = None):
    """``(scenario, where)`` of a recorded run, ``where`` saying what it was read from.

    In order: the scenario text the bag carries (``/run/scenario``), the run directory's copy
    (``DIR/scenario.yaml``), then, for older runs, the file and the shipped name that
    ``metrics.json`` names. ``scenario.source`` is the original file's path where known (so
    metrics.json's ``scenario_file`` is that of the run). ScenarioError when none gives one.
    """
    from vehicle_sim.scenario import ScenarioError, load_scenario

    from ftc_tools.bag_io import SCENARIO_FILE_KEY, bag_scenario, custom_data

    run_dir, bag, metrics = Path(run_dir), Path(bag), dict(metrics or {})
    copy = run_dir / "scenario.yaml"
    source = (metrics.get("scenario_file") or custom_data(bag).get(SCENARIO_FILE_KEY)
              or _simulator_scenario_param(run_dir) or str(copy))
    texts = []
    text = bag_scenario(bag)
    if text is not None:
        texts.append((text, f"the copy recorded in {bag}"))
    if copy.is_file():
        texts.append((copy.read_text(encoding="utf-8"), str(copy)))
    errors = []
    for text, where in texts:
        # the original file's directory first (a vehicle file named relative to it), then the copy's
        for src in dict.fromkeys((source, str(copy))):
            try:
                return scenario_from_text(text, src), where
            except ScenarioError as err:
                errors.append(str(err))
    for ref in (metrics.get("scenario_file"), metrics.get("scenario")):
        if ref:
            try:
                return load_scenario(ref), str(ref)
            except ScenarioError as err:
                errors.append(str(err))
    if not errors:
        raise ScenarioError(str(run_dir), "scenario", "the bag carries no scenario, and there is "
                            "no scenario.yaml nor metrics.json naming one")
    raise ScenarioError(str(run_dir), "scenario", errors[0])


def run_configuration(run_dir: str | Path, metrics: dict | None = None) -> str:
    """The run's controller configuration: metrics.json's, else the configuration whose nodes
    are those of ``DIR/params/`` with all of its fixed parameters there (the most specific one
    of several); ``unknown`` otherwise."""
    import yaml

    from ftc_tools.configurations import CONFIGURATIONS, GATE, RECORDER, SIMULATOR

    if (metrics or {}).get("configuration"):
        return str(metrics["configuration"])
    params_dir = Path(run_dir) / "params"
    files = {p.stem: p for p in params_dir.glob("*.yaml")}
    nodes = set(files) - {SIMULATOR.name, RECORDER.name, GATE.name, "vehicle"}
    matches = []
    for config in CONFIGURATIONS.values():
        if {spec.name for spec in config.nodes} != nodes:
            continue
        try:
            same = all(
                all(yaml.safe_load(files[spec.name].read_text())[spec.name]["ros__parameters"].get(k) == v
                    for k, v in spec.params.items())
                for spec in config.nodes)
        except Exception:   # noqa: BLE001 - an unreadable parameter file: no match
            same = False
        if same:
            matches.append((sum(len(spec.params) for spec in config.nodes), config.name))
    # passive_ftc and no_ftc start the same nodes: the one whose fixed parameters all hold wins
    matches.sort(reverse=True)
    if not matches or (len(matches) > 1 and matches[0][0] == matches[1][0]):
        return "unknown"
    return matches[0][1]
