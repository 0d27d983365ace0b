"""Vehicle parameters of the 4WS4WD electric vehicle: one frozen dataclass, loaded from YAML.

Every number used by the plant and by the controllers' design models lives in
:class:`VehicleParams` (SI units, angles in rad). Each field carries, in its metadata, its unit,
its allowed range and its source; the source is seed 000 Table 1 (docs/equations.md 1.1), a default
proposed in docs/equations.md (1.8, 1.11, 2.4, 2.8) or, tagged ``[proposed here]``, a value chosen
for the plant in this module (the reason is given next to it).

Cornering stiffnesses: Table 1's Cf, Cr are AXLE stiffnesses (docs/equations.md 1.2, factor-2
issue, ``tyre_factor`` = 1 default); the axle stiffness actually used is ``tyre_factor * Cf``
(:attr:`VehicleParams.Cf_axle`), and a single tyre has half of it at its static load.

The parameter file is a flat YAML mapping ``field: value`` (see
``config/vehicle_chen2019.yaml``); :func:`load_vehicle_params` reads and validates it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from ftc_common.wheels import IS_FRONT, SIDE

#: Gravitational acceleration [m/s^2] (docs/equations.md section 0, code name G_ACC).
G_ACC: Final[float] = 9.81

_T1 = "seed 000 Table 1 (docs/equations.md 1.1)"


def _p(default: float, unit: str, lo: float, hi: float, source: str) -> Any:
    """Dataclass field with unit, inclusive allowed range [lo, hi] and source in its metadata."""
    return field(default=default, metadata={"unit": unit, "range": (lo, hi), "source": source})


@dataclass(frozen=True)
class VehicleParams:
    """All vehicle parameters (SI units). Ranges are inclusive; see each field's metadata.

    Geometry follows docs/equations.md section 0: body x forward, y left; wheel positions are
    (+lf, +-bf) at the front and (-lr, +-br) at the rear (:func:`wheel_positions`).
    """

    # --- seed 000 Table 1 --------------------------------------------------------------
    m: float = _p(800.0, "kg", 100.0, 5000.0, _T1 + ": vehicle mass")
    Iz: float = _p(1000.0, "kg m^2", 50.0, 20000.0, _T1 + ": yaw moment of inertia")
    lf: float = _p(0.795, "m", 0.2, 3.0, _T1 + ": CG to front axle")
    lr: float = _p(0.975, "m", 0.2, 3.0, _T1 + ": CG to rear axle")
    bf: float = _p(0.775, "m", 0.3, 1.5, _T1 + ": front half tread (b_s)")
    br: float = _p(0.775, "m", 0.3, 1.5, _T1 + ": rear half tread (b_s)")
    r: float = _p(0.245, "m", 0.1, 0.6, _T1 + ": effective wheel radius, T_i = r * Fx_i")
    Cf: float = _p(60000.0, "N/rad", 1000.0, 500000.0,
                   _T1 + ": front cornering stiffness, AXLE value when tyre_factor = 1 (1.2)")
    Cr: float = _p(40000.0, "N/rad", 1000.0, 500000.0,
                   _T1 + ": rear cornering stiffness, AXLE value when tyre_factor = 1 (1.2)")
    tyre_factor: float = _p(1.0, "-", 1.0, 2.0,
                            "docs/equations.md 1.2 factor-2 issue: axle stiffness = tyre_factor * Cf "
                            "(1 = Table 1 values are axle stiffnesses, default; 2 = per tyre)")
    # --- proposed in docs/equations.md --------------------------------------------------------
    h: float = _p(0.50, "m", 0.1, 1.5,
                  "docs/equations.md 1.11: CG height, h/b_s = 0.65 keeps Fz > 0 at 0.8 g")
    J_w: float = _p(1.0, "kg m^2", 0.1, 10.0,
                    "docs/equations.md 2.8 (J_i): wheel + in-wheel-motor spin inertia")
    f_i: float = _p(0.2, "N m s/rad", 0.0, 10.0, "docs/equations.md 2.8: wheel viscous friction f_i")
    J_f: float = _p(1.0, "kg m^2", 0.05, 20.0,
                    "docs/equations.md 2.8: front steering inertia at road-wheel level")
    J_r: float = _p(1.0, "kg m^2", 0.05, 20.0,
                    "docs/equations.md 2.8: rear steering inertia at road-wheel level (eq 4 row 7)")
    B_f: float = _p(20.0, "N m s/rad", 0.0, 1000.0, "docs/equations.md 2.8: front steering damping")
    B_r: float = _p(20.0, "N m s/rad", 0.0, 1000.0,
                    "docs/equations.md 2.8: rear steering damping (eq 4 row 7)")
    steer_torque_max: float = _p(500.0, "N m", 1.0, 5000.0,
                                 "docs/equations.md 2.8: |U_f|, |U_r| limit of the steering actuators")
    motor_torque_max: float = _p(400.0, "N m", 10.0, 5000.0,
                                 "docs/equations.md 1.8: T_max per in-wheel motor")
    f_r: float = _p(0.015, "-", 0.0, 0.1, "docs/equations.md 1.8: rolling-resistance coefficient")
    width: float = _p(1.7, "m", 0.5, 3.0, "docs/equations.md 2.2: vehicle width W_veh")
    rear_steer_max: float = _p(0.1745, "rad", 0.0, 0.8,
                               "docs/equations.md 2.4: rear road-wheel angle limit (10 deg), hard stop")
    rear_steer_rate_max: float = _p(0.5, "rad/s", 0.01, 10.0,
                                    "docs/equations.md 2.4: rear steer rate limit (angle-mode servo)")
    # --- proposed here (plant only) ------------------------------------------------------
    motor_tau: float = _p(0.02, "s", 1e-3, 0.5,
                          "[proposed here] in-wheel motor torque lag: inverter + bus latency of "
                          "~2 control periods; the current loop itself is faster")
    front_steer_max: float = _p(0.6, "rad", 0.05, 1.0,
                                "[proposed here] front road-wheel angle hard stop (34 deg, a "
                                "typical passenger car); above the controllers' 0.5 rad "
                                "saturation (docs/equations.md 1.9) so the controller limit binds")
    front_steer_tau: float = _p(0.03, "s", 1e-3, 0.5,
                                "[proposed here] front angle-servo lag: pole at 33 rad/s, 2x the "
                                "fastest seed-000 observer pole (16 rad/s), 3 periods of a 10 ms "
                                "control loop, within the 20-50 ms of production EPS position "
                                "loops")
    front_steer_rate_max: float = _p(1.0, "rad/s", 0.01, 10.0,
                                     "[proposed here] front road-wheel rate limit (57 deg/s, ~900 "
                                     "deg/s at the hand wheel for ratio 16: evasive-manoeuvre "
                                     "EPS); 5x the ~0.2 rad/s a double lane change needs")
    rear_steer_tau: float = _p(0.03, "s", 1e-3, 0.5,
                               "[proposed here] rear angle-servo lag, same actuator class as "
                               "the front one")
    steer_velocity_tau: float = _p(0.005, "s", 1e-4, 0.1,
                                   "[proposed here] inner velocity loop of the angle servos, "
                                   "makes the steering rate a continuous state (5x faster than "
                                   "the angle lag)")
    rear_aligning_stiffness: float = _p(0.0, "N m/rad", 0.0, 10000.0,
                                        "docs/equations.md 2.1: M_Tr = k_sa * d_r on the torque-driven "
                                        "rear axle; 0 = M_Tr neglected as in seed 001")
    long_slip_stiffness: float = _p(20.0, "1 (N/N per unit slip)", 1.0, 100.0,
                                    "[proposed here] longitudinal slip stiffness / Fz, "
                                    "C_kappa = 20 * Fz (passenger-car tyres: 15-25)")
    cornering_load_exponent: float = _p(0.8, "-", 0.0, 1.0,
                                        "[proposed here] C_alpha ~ (Fz/Fz0)^n: degressive with "
                                        "load as real tyres, exact at static load")
    slip_speed_eps: float = _p(2.0, "m/s", 0.1, 10.0,
                               "[proposed here] slip denominators use max(|v_wheel|, eps): no "
                               "singularity at rest; keeps the wheel-slip pole < 2/dt at 1 ms")
    load_transfer_tau: float = _p(0.05, "s", 1e-3, 1.0,
                                  "[proposed here] first-order lag of the accelerations feeding "
                                  "the load transfer of eq 29 (stands in for roll/pitch "
                                  "dynamics, ~1.5 Hz body modes; breaks the algebraic loop)")

    def __post_init__(self) -> None:
        problem = _range_problem({f.name: getattr(self, f.name) for f in fields(self)})
        if problem:
            raise ValueError(problem)

    # --- derived quantities ------------------------------------------------------------
    @property
    def l(self) -> float:  # noqa: E743 - the paper's symbol
        """Wheelbase l = lf + lr [m] (docs/equations.md 1.1)."""
        return self.lf + self.lr

    @property
    def wheelbase(self) -> float:
        """Same as :attr:`l` [m]."""
        return self.l

    @property
    def Cf_axle(self) -> float:
        """Front axle cornering stiffness tyre_factor * Cf [N/rad] (docs/equations.md 1.2)."""
        return self.tyre_factor * self.Cf

    @property
    def Cr_axle(self) -> float:
        """Rear axle cornering stiffness tyre_factor * Cr [N/rad] (docs/equations.md 1.2)."""
        return self.tyre_factor * self.Cr

    @property
    def static_axle_loads(self) -> tuple[float, float]:
        """Static (front, rear) axle loads m*g*lr/l, m*g*lf/l [N] (eq 29 with ax = ay = 0)."""
        w = self.m * G_ACC / self.l
        return w * self.lr, w * self.lf

    @property
    def static_wheel_loads(self) -> tuple[float, float, float, float]:
        """Static per-wheel loads in WHEELS order [N] (eq 29 with ax = ay = 0)."""
        return tuple(float(v) for v in static_wheel_loads(self))  # type: ignore[return-value]

    @property
    def understeer_gradient(self) -> float:
        """K_us = m*(lr*Cr - lf*Cf)/(l*Cf*Cr) with axle stiffnesses [rad/(m/s^2)].

        Steady-state single-track yaw-rate gain r/delta_f = vx/(l + K_us*vx^2) (from eqs 6, 7
        with beta_dot = gamma_dot = 0). Negative = oversteer (the Table 1 car with
        tyre_factor 1: Cf*lf - Cr*lr = 8700 N m/rad > 0, docs/equations.md 1.2).
        """
        cf, cr = self.Cf_axle, self.Cr_axle
        return self.m * (self.lr * cr - self.lf * cf) / (self.l * cf * cr)

    @property
    def critical_speed(self) -> float:
        """Oversteer critical speed sqrt(l/(-K_us)) [m/s]; inf if the car understeers.

        docs/equations.md 1.2: 32.9 m/s with tyre_factor 1, 46.5 m/s with 2.
        """
        k = self.understeer_gradient
        return math.sqrt(self.l / -k) if k < 0.0 else math.inf


def static_wheel_loads(p: VehicleParams) -> NDArray[np.float64]:
    """Static wheel loads [N] in WHEELS order: m*g*lr/(2l) front, m*g*lf/(2l) rear (eq 29)."""
    front, rear = p.static_axle_loads
    return np.array([0.5 * (front if is_front else rear) for is_front in IS_FRONT])


def wheel_positions(p: VehicleParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wheel-centre positions (x_i, y_i) [m] in the body frame, WHEELS order.

    x forward, y left (docs/equations.md section 0): front (+lf, +-bf), rear (-lr, +-br).
    """
    x = np.array([p.lf if is_front else -p.lr for is_front in IS_FRONT])
    y = np.array([side * (p.bf if is_front else p.br) for side, is_front in zip(SIDE, IS_FRONT)])
    return x, y



# --- loading -------------------------------------------------------------------------------

_FIELDS: Final = {f.name: f for f in fields(VehicleParams)}


def _allowed(name: str) -> str:
    lo, hi = _FIELDS[name].metadata["range"]
    return f"allowed range [{lo:g}, {hi:g}] {_FIELDS[name].metadata['unit']}"


def _range_problem(values: Mapping[str, Any]) -> str | None:
    """Why one of ``values`` (field -> number) is not a finite number in its range; else None."""
    for name, value in values.items():
        lo, hi = _FIELDS[name].metadata["range"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"field {name!r} = {value!r} is not a number; {_allowed(name)}"
        if not (math.isfinite(value) and lo <= value <= hi):
            return f"field {name!r} = {value!r} is out of range; {_allowed(name)}"
    return None


def _as_number(value: Any) -> Any:
    """Numbers pass; numeric text such as '6e4' (a string for YAML 1.1) is converted."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def config_dirs() -> list[Path]:
    """Directories searched for ``vehicle_<name>.yaml``: installed share first, then source."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("ftc_common")) / "config")
    except Exception:  # ament_index_python missing, or the package is not installed
        pass
    dirs.append(Path(__file__).resolve().parents[1] / "config")
    return dirs


def resolve_vehicle_file(name_or_path: str) -> Path:
    """Path of a vehicle file: ``*.yaml`` is a path, otherwise ``vehicle_<name>.yaml``.

    A name is looked up in :func:`config_dirs` (the first directory holding the file wins);
    raises FileNotFoundError naming the places searched.
    """
    if name_or_path.endswith((".yaml", ".yml")):
        path = Path(name_or_path).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"vehicle parameter file {str(path)!r} does not exist")
        return path
    searched = [d / f"vehicle_{name_or_path}.yaml" for d in config_dirs()]
    for path in searched:
        if path.is_file():
            return path
    raise FileNotFoundError(
        f"no vehicle parameter set {name_or_path!r}; looked for "
        + ", ".join(str(p) for p in searched))


def load_vehicle_params(name_or_path: str = "chen2019",
                        overrides: Mapping[str, float] | None = None) -> VehicleParams:
    """Read a flat YAML ``field: value`` file into :class:`VehicleParams`, then apply overrides.

    ``name_or_path``: a set name (``chen2019`` -> ``vehicle_chen2019.yaml`` in the package's
    config directory, see :func:`resolve_vehicle_file`) or a path ending in ``.yaml``.
    The file must give every field exactly once. Unknown or missing keys, non-numeric values
    and values out of a field's range raise ValueError with one message naming the file, the
    field and its allowed range; ``overrides`` are checked the same way.
    """
    path = resolve_vehicle_file(name_or_path)
    import yaml  # PyYAML; imported here so that importing this module stays cheap

    with open(path, encoding="utf-8") as stream:
        try:
            data = yaml.safe_load(stream)
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: expected a flat mapping 'field: value', got {type(data).__name__}")
    values = _checked(data, f"{path}", require_all=True)
    if overrides:
        values.update(_checked(dict(overrides), f"{path} (overrides)", require_all=False))
    return VehicleParams(**values)


def _checked(data: dict[Any, Any], where: str, require_all: bool) -> dict[str, float]:
    for key in data:
        if key not in _FIELDS:
            raise ValueError(
                f"{where}: unknown field {key!r}; allowed fields: {', '.join(_FIELDS)}")
    if require_all:
        for name in _FIELDS:
            if name not in data:
                raise ValueError(f"{where}: missing field {name!r} ({_allowed(name)})")
    values = {key: _as_number(value) for key, value in data.items()}
    problem = _range_problem(values)
    if problem:
        raise ValueError(f"{where}: {problem}")
    return {key: float(value) for key, value in values.items()}


_VEHICLE_CACHE: dict = {}
_VEHICLE_CACHE_SIZE = 32
_RESOLVED: dict = {}   # vehicle set name -> its file


def vehicle_params(name_or_path: str, overrides=None):
    """``load_vehicle_params(name_or_path, overrides)``, cached by the
    file's path and content and the overrides: the stages of one run (and every run of a
    campaign) share one parse of the same file. Errors are load_vehicle_params' own; a file
    that changes is read again (the key holds its bytes); a set name's file is resolved once
    per process. The result is a frozen dataclass (shared)."""
    try:
        # a set name's file is looked up once per process (config_dirs asks the ament index)
        path = _RESOLVED.get(name_or_path)
        if path is None or not path.is_file():
            path = resolve_vehicle_file(name_or_path)
            if not name_or_path.endswith(('.yaml', '.yml')):
                _RESOLVED[name_or_path] = path
        key = (str(path), path.read_bytes(),
               None if not overrides else tuple(sorted(dict(overrides).items())))
        hash(key)
    except (OSError, TypeError, ValueError, AttributeError):
        return load_vehicle_params(name_or_path, overrides)   # raises its own message
    params = _VEHICLE_CACHE.get(key)
    if params is None:
        params = load_vehicle_params(name_or_path, overrides)
        if len(_VEHICLE_CACHE) >= _VEHICLE_CACHE_SIZE:
            _VEHICLE_CACHE.clear()
        _VEHICLE_CACHE[key] = params
    return params
