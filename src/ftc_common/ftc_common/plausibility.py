"""Physical ranges of the message fields the stages read, declared once (issue 10 item 6).

A finite value is not yet a plausible one: 1e30 m/s on the path measurement is finite, and
it crashed the observer's pole placement; 1e30 on the IMU drove g_hat to 5e29 and the car
572 m off the path with no diagnostic. Every executor of a stage spec (``StageNode``, the
headless ``HeadlessStage``) therefore checks, before the step, every field the step reads
against the range below; a value outside it (NaN and +-inf included: they compare False with
every bound, a wrong-length array, a non-number) is refused like a NaN: the stage holds its
last output, says ERROR naming topic, field, value and range, and integrates nothing.

Pure (no rclpy). Three tables:

* :data:`BOUNDS`: message type -> field path -> :class:`Bound` (lo, hi, unit, why; ``size``
  for a fixed-length array, every element in [lo, hi]). Each bound is justified by the
  vehicle (``ftc_common/config/vehicle_chen2019.yaml``) or by physics in ``why``. They are
  wide on purpose (a factor 2-10 above anything the vehicle can do): they catch a broken
  sensor, a runaway estimator or a corrupted message, never a hard but real manoeuvre (no
  shipped run comes near one: tests/test_golden.py, test_headless).
* :data:`READS`: stage name -> input key -> the field paths its step reads (a callable of the
  parameters where that depends on them). ``header`` is not listed: the stamp is the lockstep
  key, already matched by the input collection.
* :func:`compile_checks`: per spec input, the precompiled getters (``operator.attrgetter``)
  with their bounds, built once when the stage starts, and the same checks generated as one
  function of inline comparisons; :func:`violations` runs that one on a period's inputs and
  the getters only when a value is refused (to name it).
"""
from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

PI = math.pi


@dataclass(frozen=True)
class Bound:
    """lo <= value <= hi [unit] (why: the physical reason); ``size``: a fixed-length array
    of that many elements, each in [lo, hi]."""

    lo: float
    hi: float
    unit: str
    why: str
    size: int | None = None

    def text(self) -> str:
        return f"[{self.lo:g}, {self.hi:g}] {self.unit}".rstrip()


# --- the reasons, once ------------------------------------------------------------------------
# Vehicle (vehicle_chen2019.yaml): m 800 kg, Iz 1000 kg m^2, wheelbase lf + lr = 1.77 m, wheel
# radius r 0.245 m, front hard stop 0.6 rad, rear hard stop 0.1745 rad, servo rate limits 1.0
# and 0.5 rad/s, motor limit 400 N m, steering actuator limit 500 N m.

_E = ("100 m = 25 lane widths off the path: no projection of a car on its road is that far; "
      "the monitor's road-exit margin is ~1 m")
_PSI = ("heading error is wrapped to (-pi, pi] by the sensor; 0.1 rad of margin for noise "
        "added after the wrap")
_RHO = ("the tightest turn of the car, wheelbase 1.77 m at the 0.6 rad front stop, is "
        "R = 1.77/tan(0.6) = 2.6 m (|rho| = 0.39 1/m); no road bends tighter than 1 m radius")
_VX = ("100 m/s = 360 km/h, far above the car's top speed (4 x 400 N m / 0.245 m against drag) "
       "and every scenario (<= 25 m/s); reversing allowed up to 5 m/s (a car rolling back or "
       "parking: physically possible, and the design model clamps vx to v_min, so a refusal "
       "would only blind the stage)")
_POS = ("1000 km: the planar map frame of a run (scenarios span < 2 km); beyond it earth "
        "curvature makes a planar map meaningless")
_PSI_D = ("the path tangent angle is continuous (unwrapped), 2 pi per lap: 1e4 rad is 1600 laps")
_YAW = ("|r| <= sqrt(mu g / R_min) = sqrt(9.81 / 2.6) = 1.9 rad/s for any speed at the friction "
        "limit (r = v/R and r = a_y/v); 5 rad/s also covers a spinning car")
_ACC = ("tyre friction limits the planar acceleration to mu g ~ 10 m/s^2; 50 m/s^2 = 5 g "
        "covers kerb strikes and noise spikes, beyond it is a crash or a broken sensor")
_QUAT = "a unit quaternion's components lie in [-1, 1]"
_V = "|v| <= 100 m/s, the speed bound of the longitudinal speed"
_STEER = "road-wheel hard stops at 0.6 rad (front) and 0.1745 rad (rear); 1 rad allows overshoot and noise"
_RATE = "servo rate limits 1.0 rad/s (front) and 0.5 rad/s (rear); 20 rad/s is 20x the faster one"
_OMEGA = "100 m/s / 0.245 m = 408 rad/s at the speed bound; 500 rad/s adds wheel slip"
_TQ = "motor limit 400 N m (vehicle file); 5000 N m is 12x it"
_BETA = ("sideslip is atan(vy/vx), within +-pi/2 by definition; an estimate beyond it is a "
         "diverged observer")
_EST_YAW = "the yaw-rate bound of the IMU (5 rad/s)"
_INJ = ("output injection H (y - C x_hat) with |H| < 100 1/s at the default poles and the "
        "output errors bounded by the measurement bounds (100 m): 1e4 in units of x_dot")
_OUT_ERR = "y - C x_hat of bounded measurements and estimates: 200 (m, rad, rad/s)"
_GHAT = ("g_hat is the lumped fault in units of x_dot (rad/s^2, m/s): a whole-car yaw moment "
         "of 4 x 400 N m x 0.775 m / 0.245 m ~ 5000 N m gives 5 rad/s^2 (/Iz 1000 kg m^2); the "
         "largest fault-free |g_hat| of the shipped runs is 2.65; 1e3 is 200x the physical one")
_GNORM = "the Euclidean norm of g_hat's 4 entries: 2 x 1e3"
_DF_CMD = "front command: the SMC's steer_limit 0.5 rad and the hard stop 0.6 rad; 1 rad with margin"
_MZ = ("DeltaMz the four motors can make: 4 x 400 N m / 0.245 m x 0.775 m = 5061 N m, and the "
       "SMC clips to its yaw_moment_limit (5000 N m); 1e4 N m is 2x")
_MODE = "MonitorStatus.NOMINAL (0) or REAR_STEER_ACTIVE (1)"
_DR_CMD = "rear command: the hard stop 0.1745 rad, 1 rad with margin"
_UR = "steering actuator limit 500 N m (vehicle file); 5000 N m is 10x"


def _wheels(lo: float, hi: float, unit: str, why: str, prefix: str) -> dict[str, Bound]:
    return {f"{prefix}.{w}": Bound(lo, hi, unit, why)
            for w in ("front_left", "front_right", "rear_left", "rear_right")}


#: message type -> field path -> Bound (module docstring)
BOUNDS: dict[str, dict[str, Bound]] = {
    "ftc_msgs/msg/PathMeasurement": {
        "lateral_offset": Bound(-100.0, 100.0, "m", _E),
        "heading_error": Bound(-PI - 0.1, PI + 0.1, "rad", _PSI),
        "curvature": Bound(-1.0, 1.0, "1/m", _RHO),
        "arc_length": Bound(-1e6, 1e6, "m", _POS),
        "longitudinal_speed": Bound(-5.0, 100.0, "m/s", _VX),
        "reference_speed": Bound(-5.0, 100.0, "m/s", _VX),
        "reference_x": Bound(-1e6, 1e6, "m", _POS),
        "reference_y": Bound(-1e6, 1e6, "m", _POS),
        "reference_heading": Bound(-1e4, 1e4, "rad", _PSI_D),
    },
    "sensor_msgs/msg/Imu": {
        "angular_velocity.z": Bound(-5.0, 5.0, "rad/s", _YAW),
        "linear_acceleration.x": Bound(-50.0, 50.0, "m/s^2", _ACC),
        "linear_acceleration.y": Bound(-50.0, 50.0, "m/s^2", _ACC),
    },
    "nav_msgs/msg/Odometry": {
        "pose.pose.position.x": Bound(-1e6, 1e6, "m", _POS),
        "pose.pose.position.y": Bound(-1e6, 1e6, "m", _POS),
        "pose.pose.orientation.z": Bound(-1.0, 1.0, "", _QUAT),
        "pose.pose.orientation.w": Bound(-1.0, 1.0, "", _QUAT),
        "twist.twist.linear.x": Bound(-5.0, 100.0, "m/s", _VX),
        "twist.twist.linear.y": Bound(-100.0, 100.0, "m/s", _V),
        "twist.twist.angular.z": Bound(-5.0, 5.0, "rad/s", _YAW),
    },
    "ftc_msgs/msg/ActuatorState": {
        "front_steer_angle": Bound(-1.0, 1.0, "rad", _STEER),
        "rear_steer_angle": Bound(-1.0, 1.0, "rad", _STEER),
        "front_steer_rate": Bound(-20.0, 20.0, "rad/s", _RATE),
        "rear_steer_rate": Bound(-20.0, 20.0, "rad/s", _RATE),
        **_wheels(-500.0, 500.0, "rad/s", _OMEGA, "wheel_speed"),
        **_wheels(-5000.0, 5000.0, "N m", _TQ, "applied_torque"),
    },
    "ftc_msgs/msg/StateEstimate": {
        "sideslip": Bound(-PI / 2, PI / 2, "rad", _BETA),
        "yaw_rate": Bound(-5.0, 5.0, "rad/s", _EST_YAW),
        "heading_error": Bound(-PI - 0.1, PI + 0.1, "rad", _PSI),
        "lateral_offset": Bound(-100.0, 100.0, "m", _E),
        "longitudinal_speed": Bound(-5.0, 100.0, "m/s", _VX),
        "output_error": Bound(-200.0, 200.0, "", _OUT_ERR, size=3),
        "injection": Bound(-1e4, 1e4, "", _INJ, size=4),
    },
    "ftc_msgs/msg/FaultEstimate": {
        "g_hat": Bound(-1e3, 1e3, "", _GHAT, size=4),
        "g_hat_norm": Bound(0.0, 2e3, "", _GNORM),
        "g1_hat_norm": Bound(0.0, 2e3, "", _GNORM),
    },
    "ftc_msgs/msg/UpperLayerCommand": {
        "front_steer": Bound(-1.0, 1.0, "rad", _DF_CMD),
        "yaw_moment": Bound(-1e4, 1e4, "N m", _MZ),
    },
    "ftc_msgs/msg/MonitorStatus": {
        "mode": Bound(0, 1, "", _MODE),
    },
    # the plant's inputs (no stage reads them: the fuzz test checks what reached the plant)
    "ftc_msgs/msg/SteeringCommand": {
        "angle": Bound(-1.0, 1.0, "rad", _DF_CMD),
    },
    "ftc_msgs/msg/RearSteerCommand": {
        "reference_angle": Bound(-1.0, 1.0, "rad", _DR_CMD),
        "actuator_torque": Bound(-5000.0, 5000.0, "N m", _UR),
    },
    "ftc_msgs/msg/WheelTorques": {
        **_wheels(-5000.0, 5000.0, "N m", _TQ, "torque"),
    },
}

_PATH_SEED000 = ("lateral_offset", "heading_error", "curvature", "longitudinal_speed")
_ODOM = ("pose.pose.position.x", "pose.pose.position.y", "pose.pose.orientation.z",
         "pose.pose.orientation.w", "twist.twist.linear.x", "twist.twist.linear.y",
         "twist.twist.angular.z")
_YAW_RATE = ("angular_velocity.z",)
_CMD = ("front_steer", "yaw_moment")

#: stage -> input key -> field paths its step reads (or params -> field paths)
READS: dict[str, dict[str, tuple[str, ...] | Callable[[Mapping[str, Any]], tuple[str, ...]]]] = {
    # the latched reference path is checked as a whole when it is rebuilt
    # (ftc_common.reference_path.path_from_poses: finite, ordered, drivable), not per period
    "path_tracker": {"odom": _ODOM[:6]},      # the pose and the planar velocity
    "observer": {
        "path": _PATH_SEED000, "imu": _YAW_RATE, "actuators": ("rear_steer_angle",), "cmd": _CMD,
    },
    "fault_estimator": {
        "state": ("sideslip", "yaw_rate", "heading_error", "lateral_offset", "longitudinal_speed",
                  "injection"),
        "path": ("curvature",), "actuators": ("rear_steer_angle",), "cmd": _CMD,
    },
    "smc_controller": {
        "state": ("sideslip",),
        "fault": lambda p: ("g_hat",) if p["use_fault_estimate"] else (),
        "path": _PATH_SEED000, "imu": _YAW_RATE, "actuators": ("rear_steer_angle",),
    },
    "torque_allocator": {
        "cmd": ("yaw_moment",), "state": ("sideslip",), "fault": ("g1_hat_norm",),
        "path": ("longitudinal_speed", "reference_speed"),
        "imu": ("linear_acceleration.x", "linear_acceleration.y"),
        "actuators": ("front_steer_angle", "rear_steer_angle"),
        # the isolation's names only: an unknown name caps no wheel (isolated_wheel_caps)
        "monitor": (),
    },
    "baseline_controller": {
        "path": (*_PATH_SEED000, "reference_speed"), "imu": _YAW_RATE,
    },
    "front_nominal_controller": {
        "path": ("lateral_offset", "heading_error", "curvature", "longitudinal_speed",
                 "reference_speed", "arc_length", "reference_x", "reference_y",
                 "reference_heading"),
        "imu": _YAW_RATE, "odom": _ODOM,
    },
    "rear_steer_controller": {
        "status": ("mode",), "imu": _YAW_RATE, "odom": _ODOM,
        "actuators": ("front_steer_angle", "rear_steer_angle", "rear_steer_rate"),
    },
    "fault_monitor": {
        "path": ("lateral_offset",), "fault": ("g_hat_norm",),
    },
    "learned_monitor": {
        "path": _PATH_SEED000, "imu": _YAW_RATE, "odom": _ODOM[:2], "state": ("output_error",),
        "fault": ("g_hat",),
        "actuators": ("front_steer_angle", "applied_torque.front_left", "applied_torque.front_right",
                      "applied_torque.rear_left", "applied_torque.rear_right"),
        "steer_cmd": ("angle",),
        "torques": ("torque.front_left", "torque.front_right", "torque.rear_left",
                    "torque.rear_right"),
    },
}


def reads(stage: str, key: str, params: Mapping[str, Any]) -> tuple[str, ...]:
    """The field paths stage ``stage`` reads of its input ``key`` with ``params``
    (KeyError: the stage or input is not in :data:`READS`)."""
    fields = READS[stage][key]
    return tuple(fields(params)) if callable(fields) else tuple(fields)


@dataclass(frozen=True)
class Violation:
    """A refused value: where it was read and the range it left."""

    topic: str
    field: str
    value: Any
    bound: Bound

    def text(self) -> str:
        return f"{self.topic} {self.field}={self.value!r} outside {self.bound.text()}"


#: (input key, topic, ((field path, getter, lo, hi, size, bound), ...)) per checked input
Checks = tuple[tuple[str, str, tuple[tuple[str, Callable[[Any], Any], float, float, int | None, Bound], ...]], ...]


class CompiledChecks(tuple):
    """:data:`Checks` with ``fast(inputs) -> bool``: every read field in range, as one
    generated function of plain attribute reads and comparisons (:func:`_fast_check`);
    :func:`violations` runs it first and the detailed checks only when it says no."""

    fast: Callable[[Mapping[str, Any]], bool]


def _fast_check(checks: Checks) -> Callable[[Mapping[str, Any]], bool]:
    """One function doing the comparisons of ``checks`` inline (the bounds are bound as
    constants, the field paths are attribute chains): True when every present input's every
    read field is within its bound. It may raise on a malformed message (a missing field, a
    string); :func:`violations` then takes the detailed path, which names it."""
    lines = ['def fast(inputs):', '    get = inputs.get']
    consts: dict[str, Any] = {}
    for j, (key, _topic, fields) in enumerate(checks):
        lines += [f'    m = get({key!r})', '    if m is not None:']
        for i, (path, _get, lo, hi, size, _bound) in enumerate(fields):
            if not all(part.isidentifier() for part in path.split('.')):
                raise ValueError(f'field path {path!r} is not an attribute chain')
            a, b = f'lo_{j}_{i}', f'hi_{j}_{i}'
            consts[a], consts[b] = lo, hi
            lines.append(f'        v = m.{path}')
            if size is None:
                lines += [f'        if not {a} <= v <= {b}:', '            return False']
            else:
                lines += [f'        if len(v) != {int(size)}:', '            return False',
                          '        for x in v:', f'            if not {a} <= x <= {b}:',
                          '                return False']
    lines.append('    return True')
    namespace = dict(consts)
    exec('\n'.join(lines), namespace)     # noqa: S102 - our own source, from BOUNDS and READS
    return namespace['fast']


def compile_checks(spec: Any, params: Mapping[str, Any]) -> Checks:
    """The precompiled checks of ``spec``'s inputs with ``params`` (every input it reads;
    KeyError naming the field when a read field has no bound, so a stage cannot start
    with an unchecked input), with their one-function form (:class:`CompiledChecks`)."""
    out = []
    for inp in (*spec.current(params), *spec.previous(params)):
        table = BOUNDS.get(inp.type_name, {})
        fields = []
        for path in reads(spec.name, inp.key, params):
            if path not in table:
                raise KeyError(f"{spec.name}: input {inp.key} ({inp.type_name}) reads {path}, "
                               "which has no bound in ftc_common.plausibility.BOUNDS")
            b = table[path]
            fields.append((path, operator.attrgetter(path), b.lo, b.hi, b.size, b))
        if fields:
            out.append((inp.key, inp.topic, tuple(fields)))
    checks = CompiledChecks(out)
    checks.fast = _fast_check(checks)
    return checks


def violations(checks: Checks, inputs: Mapping[str, Any]) -> list[Violation]:
    """Every read field of ``inputs`` (input key -> message, None: absent, e.g. the previous
    command at the first period) outside its bound; [] when all are plausible."""
    fast = getattr(checks, 'fast', None)
    if fast is not None:
        try:
            if fast(inputs):
                return []
        except Exception:   # noqa: BLE001 - malformed: the detailed checks below name it
            pass
    bad: list[Violation] = []
    for key, topic, fields in checks:
        msg = inputs.get(key)
        if msg is None:
            continue
        for path, get, lo, hi, size, bound in fields:
            try:
                v = get(msg)
                if size is None:
                    if lo <= v <= hi:
                        continue
                    bad.append(Violation(topic, path, v, bound))
                    continue
                if len(v) != size:
                    bad.append(Violation(topic, f"{path} (length {len(v)}, expected {size})",
                                         _short(v), bound))
                    continue
                for i, x in enumerate(v):
                    if not lo <= x <= hi:
                        bad.append(Violation(topic, f"{path}[{i}]", float(x), bound))
                        break
            except Exception:   # noqa: BLE001 - a missing field, a string, None: malformed
                bad.append(Violation(topic, f"{path} (malformed)", _short(_safe_get(get, msg)),
                                     bound))
    return bad


def _safe_get(get: Callable[[Any], Any], msg: Any) -> Any:
    try:
        return get(msg)
    except Exception:   # noqa: BLE001
        return "<missing>"


def _short(v: Any) -> Any:
    if isinstance(v, (str, bytes)):
        return v
    try:
        seq = list(v)
    except Exception:   # noqa: BLE001
        return v
    return seq if len(seq) <= 6 else f"<{len(seq)} values: {seq[:3]}...>"


def describe(bad: list[Violation]) -> str:
    """One line for /diagnostics naming every refused value with its range."""
    return "; ".join(v.text() for v in bad)
