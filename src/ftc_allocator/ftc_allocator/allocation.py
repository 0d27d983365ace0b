"""
Orientated tyre-force allocation to four in-wheel motors (seed 000, eqs 23-32).

The lower layer of Chen et al. 2019 turns the yaw-moment demand DeltaMz of the sliding-mode
controller into four longitudinal tyre forces Fx_i and motor torques T_i = r*Fx_i by
minimising (docs/equations.md 1.8)

    (23) J = kf*Fx'*W*Fx + (1 - kf)*(Bx*Fx - DeltaMz)^2,

with load-dependent weights W (eqs 29, 31) and an adaptive trade-off kf (eq 32'). The default
adds a total-force row that keeps the speed (docs/equations.md 1.8 "Speed keeping") and the
actuator limits with re-allocation (docs/equations.md 1.8 "Actuator limits").

Implementation defaults and their options (tags as in docs/equations.md):

* ``bx_convention``: ``'physical'`` row (3') [fix, default] or the ``'paper_literal'`` row (3).
* ``kf_mode``: ``'adaptive'`` (32') [fix, default] or ``'fixed'`` (kf_fixed; the "without FTC"
  baseline of docs/equations.md 1.10 uses kf = 0.5).
* ``speed_keeping``: ``'augmented'`` [fix/proposed, default], ``'load_proportional'`` (eq 30
  split added to the moment allocation (27)) or ``'none'`` (27 only, as printed).
* speed integral ``k_i`` [proposed]: the plant's wheel viscous loss (~266 N at 20 m/s) is not in
  the feed-forward f_r*m*g, so a pure P law leaves a steady speed error; an integral term with
  clamping and conditional-integration anti-windup removes it.
* ``force_row_weight`` [proposed]: Q = diag(force_row_weight*b_s^2, 1); 100 by default, 1 as
  in docs/equations.md 1.8 (see :class:`AllocatorParams` for the measured reason).

Conventions (docs/equations.md section 0): body x forward, y left; yaw moment CCW positive; steering
angles positive to the left. Every per-wheel array is in :data:`ftc_common.wheels.WHEELS` order
(front_left, front_right, rear_left, rear_right); seed 000 numbers wheels 1 = FR, 2 = FL,
3 = RL, 4 = RR, and :data:`ftc_common.wheels.SEED000_NUMBER` maps between the two wherever a
printed formula depends on the number.

The equations are numpy functions below (the readable forms); :meth:`TorqueAllocator.step` runs
them as the compiled kernel :func:`ftc_allocator.allocation_kernel.allocation_step` (numba,
equal to the last bit to the float-list code it replaced). No ROS imports (the node
``allocator_node`` wraps :class:`TorqueAllocator`).
"""
from __future__ import annotations

from dataclasses import dataclass
import copy
import math
import sys
from typing import Any, Callable, Optional

from ftc_allocator import allocation_kernel as _k
from ftc_allocator.allocation_kernel import allocation_step
from ftc_common.vehicle import G_ACC
from ftc_common.wheels import IS_FRONT, SEED000_NUMBER, SIDE, WHEELS
import numpy as np
from numpy.typing import ArrayLike, NDArray
from ftc_common.params import param

FloatArray = NDArray[np.float64]

KF_MODES = ('adaptive', 'fixed')
BX_CONVENTIONS = ('physical', 'paper_literal')
SPEED_KEEPING_MODES = ('augmented', 'none', 'load_proportional')

# The per-wheel formulas below are written out for this order (FL, FR, RL, RR): +1 left,
# -1 right; the front wheels are the steered ones.
if SIDE != (1.0, -1.0, 1.0, -1.0) or IS_FRONT != (True, True, False, False):
    raise ImportError('ftc_allocator.allocation assumes WHEELS = (FL, FR, RL, RR)')
#: Seed 000 wheel number 1..4 of each WHEELS entry (1 = FR, 2 = FL, 3 = RL, 4 = RR).
_SEED_NUMBER = np.array([SEED000_NUMBER[name] for name in WHEELS])
#: (-1)^n of the seed 000 wheel number n, WHEELS order (eq 3).
_PAPER_SIGN = tuple(1.0 if n % 2 == 0 else -1.0 for n in _SEED_NUMBER.tolist())
#: |Fx| above limit*(1 + _SAT_TOL) + _SAT_ABS counts as over the limit (rounding only).
_SAT_TOL = _k.SAT_TOL
_SAT_ABS = _k.SAT_ABS
#: bool masks of the kernel's saturated-wheel bits (bit i: wheel i), copied per result
_SATURATION_MASKS = tuple(np.array([(bits >> i) & 1 for i in range(4)], dtype=bool)
                          for bits in range(16))
_SPEED_KEEPING_CODE = {'augmented': _k.SK_AUGMENTED, 'load_proportional':
                       _k.SK_LOAD_PROPORTIONAL, 'none': _k.SK_NONE}


# --- parameters and result ---------------------------------------------------------------


@dataclass(frozen=True)
class AllocatorParams:
    """
    Parameters of the tyre-force allocation (SI units).

    Defaults follow docs/equations.md 1.8 and 1.11 except:

    * ``k_i`` = 0.2 1/s^2 [proposed]: docs/equations.md has a pure P speed law, which leaves a
      steady speed error on the plant (wheel viscous loss); k_i = 0 is the printed law. With
      the speed loop lambda^2 + s_F*k_v*lambda + s_F*k_i (s_F = fraction of the total-force
      demand delivered, ~0.93-1 with the default force_row_weight) the roots are real for
      k_i <= s_F*k_v^2/4 ~ 0.23 1/s^2.
    * ``force_row_weight`` = 100 [proposed]: docs/equations.md uses Q = diag(b_s^2, 1) (weight 1).
      The augmented cost delivers only s_F = q_F/(kf/(1-kf)/(weight*b_s^2) + q_F) of the
      total-force demand (q_F = sum cos^2/w_i = 4 at delta = 0); with the nominal kf = kf_max =
      0.95 (beta_hat ~ 0) weight 1 gives s_F = 0.11 and the speed drifts by metres per second;
      weight 100 gives s_F = 0.93 (0.996 at kf = 0.5). It leaves the moment row as (27) while
      the two rows are decoupled (delta = 0, ay = 0), but under saturation the force row now
      takes priority over the moment.
    * ``mu_road``: docs/equations.md leaves it to the scenario (0.5 in case 1, 0.8 in case 2);
      set it per run.
    """

    # 'adaptive' (eq 32', default) | 'fixed'
    kf_mode: str = param("adaptive", "kf law: eq 32' adaptive, or kf_fixed", choices=("adaptive", "fixed"))
    # [-] eq 32 numerator (1.11: kf 0.5 at 0.01 rad, 1 rad/s^2)
    kf0: float = param(
        5e-3, "eq 32' numerator", 1e-9, 10.0)
    # [-] eq 32' clamp (1.11)
    kf_min: float = param(
        0.05, "eq 32' lower clamp", 1e-4, 0.9999)
    # [-] eq 32' clamp (1.11)
    kf_max: float = param(
        0.95, "eq 32' upper clamp", 1e-4, 0.9999)
    # [-] kf of kf_mode 'fixed' ("without FTC" baseline, 1.10)
    kf_fixed: float = param(
        0.5, "kf of kf_mode fixed", 1e-4, 0.9999)
    # 'physical' (3', default) | 'paper_literal' (3)
    bx_convention: str = param(
        'physical', "yaw-moment row Bx of eq 25 (physical signs or as printed)", choices=("physical", "paper_literal"))
    # 'augmented' (default) | 'none' | 'load_proportional'
    speed_keeping: str = param(
        'augmented', "longitudinal force", choices=("augmented", "none", "load_proportional"))
    # [1/s] speed P gain, Fx_tot = m*k_v*(v_ref - vx) + ...
    k_v: float = param(1.0, "speed P gain [1/s]", 0.0, 20.0)
    # [1/s^2] speed I gain [proposed]; 0 = P law as printed
    k_i: float = param(0.2, "speed I gain [1/s^2]", 0.0, 20.0)
    # [N] |m*k_i*int(e)| clamp (~4*T_max/r, the whole car)
    integral_force_max: float = param(
        6500.0, "clamp of the speed integral force [N]", 0.0, 1e5)
    # [-] rolling-resistance feed-forward f_r*m*g
    f_r: float = param(0.015, "rolling-resistance feed-forward [-]", 0.0, 0.2)
    # [-] Q = diag(force_row_weight*b_s^2, 1) [proposed]; 1.8: 1
    force_row_weight: float = param(100.0, "weight of the total-force row [-]", 1e-6, 1e6)
    # [proposed] scales the whole demand term of (23): J = kf*Fx'WFx + (1-kf)*q_M*|Ba Fx - v|^2_Q.
    # (23) as printed (q_M = 1) adds N^2 to N^2 m^2 and so delivers only ~11 % of DeltaMz at
    # kf = 0.95, the clamp the adaptive law (32') sits at whenever |beta_hat|*||g1_hat|| is
    # small, i.e. in every fault-free run: the SMC, whose path errors act through DeltaMz, then
    # cannot follow a lane change (5.5 m). q_M = 100 1/m^2 delivers 93 % at kf = 0.95 and
    # 99.6 % at kf = 0.5, so kf still trades tyre effort against the moment, as the paper says.
    # [1/m^2] q_M; 1 = (23) as printed
    moment_row_weight: float = param(
        100.0, "weight q_M of the demand term [1/m^2]; 1 = eq 23 as printed", 1e-6, 1e6)
    # [N m] T_max per in-wheel motor (1.8)
    torque_limit: float = param(
        400.0, "motor torque limit [N m]", 1.0, 5000.0)
    # [-] road friction for |Fx_i| <= mu_road*Fz_i
    mu_road: float = param(0.8, "road friction for the tyre-force limit [-]", 0.05, 2.0)
    # [-] Fz_i >= fz_min_fraction*m*g/4 (1.8, wheel lift)
    fz_min_fraction: float = param(
        0.05, "wheel-lift clamp of the vertical loads [-]", 0.0, 1.0)
    # [-] solves of the saturate/re-solve loop (1.8: 2-3)
    passes: int = param(
        3, "saturate / re-solve passes", 1, 10)

    def __post_init__(self) -> None:
        for name, allowed in (('kf_mode', KF_MODES), ('bx_convention', BX_CONVENTIONS),
                              ('speed_keeping', SPEED_KEEPING_MODES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f'{name} must be one of {allowed}, got {getattr(self, name)!r}')
        for name in ('kf0', 'torque_limit', 'mu_road'):
            _check(name, getattr(self, name), lo=0.0, lo_open=True)
        for name in ('k_v', 'k_i', 'integral_force_max', 'f_r'):
            _check(name, getattr(self, name), lo=0.0)
        _check('force_row_weight', self.force_row_weight, lo=0.0, lo_open=True)
        _check('moment_row_weight', self.moment_row_weight, lo=0.0, lo_open=True)
        for name in ('kf_min', 'kf_max', 'kf_fixed'):
            _check(name, getattr(self, name), lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        if self.kf_min > self.kf_max:
            raise ValueError(f'kf_min ({self.kf_min}) must be <= kf_max ({self.kf_max})')
        _check('fz_min_fraction', self.fz_min_fraction, lo=0.0, hi=1.0, hi_open=True)
        if isinstance(self.passes, bool) or not isinstance(self.passes, int) \
                or not 1 <= self.passes <= 10:
            raise ValueError(f'passes must be an integer in [1, 10], got {self.passes!r}')


def _check(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf,
           lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ValueError unless ``value`` is a finite number in the given interval."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) and (value > lo if lo_open else value >= lo) \
        and (value < hi if hi_open else value <= hi)
    if not ok:
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ValueError(f'{name} must be a finite number in {interval}, got {value!r}')


@dataclass(frozen=True, eq=False)
class AllocationResult:
    """
    Result of one allocation.

    Per-wheel arrays are in WHEELS order (front_left, front_right, rear_left, rear_right).
    ``yaw_moment_achieved`` and ``total_force_achieved`` are the model rows (Bx, Ba row 1)
    applied to the final forces, i.e. what the allocator believes it delivers. The arrays are
    read-only. Equality is identity (eq=False: element-wise array comparison has no truth value).
    """

    torque: FloatArray               # [N m] motor torque commands T_i = r*Fx_i
    force: FloatArray                # [N] longitudinal tyre forces Fx_i (wheel frame)
    vertical_load: FloatArray        # [N] Fz_i (eq 29, clamped)
    kf: float                        # [-] trade-off weight used (eq 32' or fixed)
    yaw_moment_demand: float         # [N m] DeltaMz input
    yaw_moment_achieved: float       # [N m] Bx*Fx
    total_force_demand: float        # [N] Fx_tot_des (0 when speed_keeping = 'none')
    saturated: bool                  # True if any wheel ended at its (non-zero) force limit
    total_force_achieved: float = 0.0  # [N] sum_i cos(delta_i)*Fx_i
    force_limit: Optional[FloatArray] = None        # [N] per-wheel |Fx_i| limit used
    saturated_wheels: Optional[NDArray[np.bool_]] = None  # per-wheel: at its limit
    weights: Optional[FloatArray] = None            # [-] w_i (eq 31)
    valid: bool = True               # False: non-finite inputs, zero torque was returned


# --- pure functions ----------------------------------------------------------------------


def vertical_loads(vehicle: Any, ax: float, ay: float,
                   fz_min_fraction: float = 0.05) -> FloatArray:
    """
    Wheel vertical loads with load transfer, eq 29 [N], WHEELS order.

    Eq 29 in seed 000 numbering (1 FR, 2 FL, 3 RL, 4 RR)::

        Fz1,2 = lr*(m*g/(2l) +- m*ay*h/(2*bf*l)) - m*ax*h/(2l)
        Fz3,4 = lf*(m*g/(2l) -+ m*ay*h/(2*br*l)) + m*ax*h/(2l)

    ax > 0 loads the rear axle, ay > 0 (left turn) the right wheels. The clamp
    Fz_i >= fz_min_fraction*m*g/4 [proposed, wheel lift] is applied to the transfers (axle
    load, then the left/right split of each axle, as the plant does), so every wheel keeps the
    minimum and sum_i Fz_i = m*g holds even when the clamp is active.

    :param vehicle: any object with m, lf, lr, bf, br, h (e.g. ftc_common VehicleParams)
    :param ax: body longitudinal acceleration [m/s^2] (IMU at the CG, centripetal included)
    :param ay: body lateral acceleration [m/s^2], left positive
    """
    return np.array(_vertical_loads(vehicle, ax, ay, fz_min_fraction))


def _vertical_loads(vehicle: Any, ax: float, ay: float,
                    fz_min_fraction: float) -> list[float]:
    """:func:`vertical_loads` as a float list (WHEELS order: FL, FR, RL, RR; SIDE +1 left)."""
    m, lf, lr, h = vehicle.m, vehicle.lf, vehicle.lr, vehicle.h
    wheelbase = lf + lr
    mg = m * G_ACC
    fmin = fz_min_fraction * mg / 4.0
    front = min(max(mg * lr / wheelbase - m * ax * h / wheelbase, 2.0 * fmin), mg - 2.0 * fmin)
    rear = mg - front
    d_front = lr * m * ay * h / (2.0 * vehicle.bf * wheelbase)
    d_rear = lf * m * ay * h / (2.0 * vehicle.br * wheelbase)
    d_front = min(max(d_front, -(0.5 * front - fmin)), 0.5 * front - fmin)
    d_rear = min(max(d_rear, -(0.5 * rear - fmin)), 0.5 * rear - fmin)
    return [0.5 * front - d_front, 0.5 * front + d_front, 0.5 * rear - d_rear,
            0.5 * rear + d_rear]


def weights(fz: ArrayLike, m: float) -> FloatArray:
    """Allocation weights w_i = m*g/(4*Fz_i), eq 31 [-]: lightly loaded wheels cost more."""
    return m * G_ACC / (4.0 * np.asarray(fz, dtype=np.float64))


def load_proportional_split(fz: ArrayLike, total_force: float) -> FloatArray:
    """Load-proportional split Fx_i = Fz_i/sum_j(Fz_j)*total_force, eq 30 [N]."""
    fz = np.asarray(fz, dtype=np.float64)
    return fz / fz.sum() * total_force


def bx_row(vehicle: Any, front_steer: float, rear_steer: float = 0.0,
           convention: str = 'physical') -> FloatArray:
    """
    Yaw-moment effectiveness row Bx [m], DeltaMz = Bx*Fx, WHEELS order.

    ``'physical'`` (3') [fix, default]: the moment of a force Fx_i along the heading delta_i of
    a wheel at (x_i, y_i) is M = x_i*Fy - y_i*Fx, so Bx_i = x_i*sin(delta_i) - y_i*cos(delta_i)
    (FR: bf*cos(df) + lf*sin(df); FL: -bf*cos(df) + lf*sin(df); RL: -br*cos(dr) - lr*sin(dr);
    RR: br*cos(dr) - lr*sin(dr)); delta_i = front_steer at the front, rear_steer at the rear
    (docs/equations.md 1.2 and 4.3 item 1; rear_steer = 0 is the seed 000 car).

    ``'paper_literal'`` (3): Bx_n = (-1)^n*b_s*cos(delta_f) + lf*sin(delta_f) for the seed 000
    wheel number n (1 FR, 2 FL, 3 RL, 4 RR), b_s = bf at the front and br at the rear (equal in
    Table 1); rear_steer is ignored (the paper has none). For figure reproduction only: it
    pairs FR with RL and gives FR the sign of a left wheel.
    """
    return np.array(_bx_row(vehicle, front_steer, rear_steer, convention))


def _bx_row(vehicle: Any, front_steer: float, rear_steer: float,
            convention: str) -> list[float]:
    """:func:`bx_row` as a float list (x_i*sin(delta_i) - y_i*cos(delta_i), WHEELS order)."""
    if convention == 'physical':
        lf, lr, bf, br = vehicle.lf, vehicle.lr, vehicle.bf, vehicle.br
        sf, cf = math.sin(front_steer), math.cos(front_steer)
        sr, cr = math.sin(rear_steer), math.cos(rear_steer)
        return [lf * sf - bf * cf, lf * sf + bf * cf, -lr * sr - br * cr, -lr * sr + br * cr]
    if convention == 'paper_literal':
        c, sn = math.cos(front_steer), math.sin(front_steer)
        lf_s = vehicle.lf * sn
        return [sign * b_s * c + lf_s for sign, b_s in
                zip(_PAPER_SIGN, (vehicle.bf, vehicle.bf, vehicle.br, vehicle.br))]
    raise ValueError(f'convention must be one of {BX_CONVENTIONS}, got {convention!r}')


def force_row(front_steer: float, rear_steer: float = 0.0) -> FloatArray:
    """
    Total-force row [-] of the speed-keeping augmentation: cos(delta_i), WHEELS order.

    docs/equations.md 1.8 writes [cos(delta_f), cos(delta_f), 1, 1] (seed 000 has no rear
    steering); with rear steering the rear entries are cos(delta_r).
    """
    return np.array(_force_row(front_steer, rear_steer))


def _force_row(front_steer: float, rear_steer: float) -> list[float]:
    """:func:`force_row` as a float list."""
    cf, cr = math.cos(front_steer), math.cos(rear_steer)
    return [cf, cf, cr, cr]


def adaptive_kf(beta_hat: float, g1_norm: float, kf0: float = 5e-3, kf_min: float = 0.05,
                kf_max: float = 0.95) -> float:
    """
    Adaptive trade-off weight, eq 32' [fix]: clamp(kf0/max(|beta_hat|*||g1_hat||, 1e-9), ...).

    kf falls (more weight on the yaw-moment term of (23)) as the estimated sideslip and the
    estimated fault grow; the clamp keeps 0 < kf < 1, which (32) alone does not.
    A non-finite product gives kf_max (no evidence of a fault: the nominal weight).
    """
    product = abs(beta_hat) * abs(g1_norm)
    if not math.isfinite(product):
        return kf_max
    return min(max(kf0 / max(product, 1e-9), kf_min), kf_max)


def allocate_closed_form(bx: ArrayLike, w: ArrayLike, kf: float,
                         yaw_moment: float) -> FloatArray:
    """
    Closed-form minimiser (27) of J (23), Sherman-Morrison form [N].

    Fx* = (kf*W + (1-kf)*Bx'*Bx)^-1*(1-kf)*Bx'*DeltaMz becomes, with q = sum_i Bx_i^2/w_i,
    Fx*_i = (1-kf)*DeltaMz*(Bx_i/w_i)/(kf + (1-kf)*q); the achieved moment is
    DeltaMz*(1-kf)*q/(kf + (1-kf)*q) < DeltaMz (docs/equations.md 1.8, 4.1 item 10).
    Requires 0 < kf < 1 and w_i > 0 (eq 26: the Hessian is positive definite through kf*W).
    """
    bx = np.asarray(bx, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    q = float(np.sum(bx * bx / w))
    return (1.0 - kf) * yaw_moment * (bx / w) / (kf + (1.0 - kf) * q)


def allocate_augmented(rows: ArrayLike, w: ArrayLike, kf: float, demand: ArrayLike,
                       row_weights: ArrayLike) -> FloatArray:
    """
    Minimiser of the augmented cost of docs/equations.md 1.8 "Speed keeping" [N].

    J = kf*Fx'*W*Fx + (1-kf)*(Ba*Fx - v)'*Q*(Ba*Fx - v) is minimised by
    Fx* = (kf*W + (1-kf)*Ba'*Q*Ba)^-1*(1-kf)*Ba'*Q*v, evaluated with the push-through identity
    as Fx* = W^-1*Ba'*(kf/(1-kf)*Q^-1 + Ba*W^-1*Ba')^-1*v (a k x k solve for k rows, no 4x4
    inverse). With the one row Bx and Q = 1 this is exactly (27).

    :param rows: Ba, shape (k, n): e.g. [force_row; bx_row] (k = 2)
    :param w: weights w_i (eq 31), shape (n,)
    :param kf: trade-off weight, 0 < kf < 1
    :param demand: v, shape (k,): e.g. [Fx_tot_des, DeltaMz]
    :param row_weights: diagonal of Q, shape (k,), > 0: e.g. [b_s^2, 1]
    """
    ba = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    w_inv = 1.0 / np.asarray(w, dtype=np.float64)
    q = np.atleast_1d(np.asarray(row_weights, dtype=np.float64))
    v = np.atleast_1d(np.asarray(demand, dtype=np.float64))
    gram = (ba * w_inv) @ ba.T + np.diag(kf / (1.0 - kf) / q)
    return w_inv * (ba.T @ np.linalg.solve(gram, v))


Solver = Callable[[NDArray[np.bool_], FloatArray], FloatArray]


def allocate_with_limits(solve: Solver, rows: ArrayLike, demand: ArrayLike, limit: ArrayLike,
                         passes: int = 3) -> tuple[FloatArray, NDArray[np.bool_]]:
    """
    Saturate, then re-solve for the unsaturated wheels (docs/equations.md 1.8 actuator limits).

    Each pass solves for the free wheels with the demand reduced by what the saturated wheels
    deliver (v - Ba[:, sat]*Fx[sat]), clips the wheels that exceed their limit and fixes them
    at it; so what a saturated wheel cannot deliver is re-allocated to the others. The final
    forces are clipped (the last pass may still exceed a limit). A wheel with a zero limit (a
    dead motor) is fixed at 0 before the first pass.

    :param solve: ``solve(free_mask, reduced_demand) -> forces of the free wheels``
    :param rows: Ba, shape (k, 4), used to reduce the demand
    :param demand: v, shape (k,)
    :param limit: per-wheel |Fx_i| limit [N], >= 0
    :param passes: number of solves (>= 1)
    :returns: forces (4,) and the per-wheel mask of wheels at a non-zero limit (a wheel
        whose limit is 0 is unavailable, not saturated)
    """
    ba = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    v = np.atleast_1d(np.asarray(demand, dtype=np.float64))
    limit = np.asarray(limit, dtype=np.float64)
    force = np.zeros(ba.shape[1])
    free = limit > _SAT_ABS
    for _ in range(passes):
        if not free.any():
            break
        force[free] = solve(free, v - ba[:, ~free] @ force[~free])
        over = free & (np.abs(force) > limit * (1.0 + _SAT_TOL) + _SAT_ABS)
        if not over.any():
            break
        force[over] = np.clip(force[over], -limit[over], limit[over])
        free &= ~over
    force = np.clip(force, -limit, limit)
    at_limit = (limit > _SAT_ABS) & (np.abs(force) >= limit * (1.0 - _SAT_TOL))
    return force, at_limit


def speed_force_demand(m: float, k_v: float, v_ref: float, vx: float, f_r: float,
                       integral_force: float = 0.0) -> float:
    """
    Total longitudinal force demand [N] (docs/equations.md 1.8 "Speed keeping").

    Fx_tot_des = m*k_v*(v_ref - vx) + f_r*m*g, plus the [proposed] integral force
    m*k_i*int(v_ref - vx) dt computed by :class:`TorqueAllocator`.
    """
    return m * k_v * (v_ref - vx) + f_r * m * G_ACC + integral_force


# --- stateful allocator ------------------------------------------------------------------


class TorqueAllocator:
    """
    Per-period allocation of the yaw moment (and the speed-keeping force) to four motors.

    One call of :meth:`step` is step 7 of the seed 000 per-step algorithm (docs/equations.md 1.9):
    Fz (29), W (31), kf (32' or fixed), Bx (3' or 3), Fx* (27 / augmented / load-proportional),
    saturate and re-allocate, T_i = r*Fx_i. The only state is the speed integral (and the forces
    of the wheels the last result left at their limit, for its anti-windup); it lives in the
    float64 array the kernel :func:`~ftc_allocator.allocation_kernel.allocation_step` updates.
    """

    def __init__(self, vehicle_like: Any, params: AllocatorParams = AllocatorParams(),
                 period: float = 0.01) -> None:
        """
        Build the allocator.

        :param vehicle_like: duck-typed vehicle with m, lf, lr, bf, br, r, h (SI units)
        :param params: allocation parameters
        :param period: control period [s] (integrates the speed error)
        """
        for name in ('m', 'lf', 'lr', 'bf', 'br', 'r', 'h'):
            _check(f'vehicle.{name}', getattr(vehicle_like, name), lo=0.0, lo_open=True)
        _check('period', period, lo=0.0, lo_open=True)
        self._vehicle = vehicle_like
        self._params = params
        self._period = float(period)
        self._consts = _pack_constants(vehicle_like, params, self._period)
        # [S_INTEGRAL] int(v_ref - vx) dt [m]; [S_SAT_FORCE..] forces at the limit of self._last
        self._state = np.zeros(_k.N_STATE)
        self._no_cap = np.zeros(4)    # the kernel's cap argument when there is none
        self._last: Optional[AllocationResult] = None
        self.invalid_inputs = 0       # periods with non-finite inputs since reset()

    @property
    def params(self) -> AllocatorParams:
        """Current parameters."""
        return self._params

    @property
    def period(self) -> float:
        """Control period [s]."""
        return self._period

    @property
    def speed_integral(self) -> float:
        """Integral of the speed error int(v_ref - vx) dt [m] (anti-windup applied)."""
        return float(self._state[_k.S_INTEGRAL])

    @property
    def last(self) -> Optional[AllocationResult]:
        """Result of the last :meth:`step`, None after construction or :meth:`reset`."""
        return self._last

    def set_params(self, params: AllocatorParams) -> None:
        """
        Replace the parameters.

        The integral force m*k_i*int(e) is kept across a change of k_i (bumpless), then
        clamped to the new bound.
        """
        old_k_i = self._params.k_i
        self._params = params
        self._consts = _pack_constants(self._vehicle, params, self._period)
        integral = float(self._state[_k.S_INTEGRAL])
        if old_k_i > 0.0 and params.k_i > 0.0:
            integral *= old_k_i / params.k_i
        self._state[_k.S_INTEGRAL] = self._clamped_integral(integral)

    def reset(self) -> None:
        """Clear the speed integral, the last result and the invalid-input count."""
        self._state[:] = 0.0
        self._last = None
        self.invalid_inputs = 0

    def _clamped_integral(self, integral: float) -> float:
        p = self._params
        if p.k_i <= 0.0:
            return 0.0
        bound = p.integral_force_max / (self._vehicle.m * p.k_i)
        return min(max(integral, -bound), bound)

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the kernels :meth:`step` calls, on a
        scratch copy: a node calls it while it starts, so its first period does not stall
        in the compiler (ftc_common.stage_node)."""
        copy.deepcopy(self).step(0.0, 0.0, 0.0, 0.0, 10.0, 10.0, 0.0, 0.0, 0.0)

    def step(self, yaw_moment: float, front_steer: float, ax: float, ay: float, vx: float,
             v_ref: float, beta_hat: float, g1_norm: float, rear_steer: float = 0.0,
             wheel_torque_limit: Optional[ArrayLike] = None) -> AllocationResult:
        """
        Allocate one control period.

        The speed integral [proposed] is clamped (|m*k_i*int| <= integral_force_max) and not
        integrated while the last allocation had a wheel at its limit in the direction the
        error asks for (at +limit while vx < v_ref, at -limit while vx > v_ref).

        :param yaw_moment: DeltaMz demand [N m], CCW positive
        :param front_steer: front road-wheel angle delta_f [rad] (actual if measured)
        :param ax: measured body longitudinal acceleration [m/s^2]
        :param ay: measured body lateral acceleration [m/s^2], left positive
        :param vx: longitudinal speed [m/s]
        :param v_ref: reference speed [m/s]
        :param beta_hat: estimated sideslip [rad] (observer)
        :param g1_norm: ||g1_hat|| of the fault estimate (first two entries, eq 32)
        :param rear_steer: rear road-wheel angle [rad] (0 on the seed 000 car)
        :param wheel_torque_limit: optional per-wheel |T_i| caps [N m] in WHEELS order (e.g. a
            known derated or dead motor), combined with torque_limit by min
        :returns: :class:`AllocationResult`; with non-finite inputs, zero torques and
            ``valid = False`` (the speed integral is left unchanged)
        :raises ZeroDivisionError: a wheel load of exactly 0 (fz_min_fraction = 0), whose
            weight (31) is undefined
        """
        if wheel_torque_limit is None:
            cap, has_cap = self._no_cap, False
        else:
            cap = np.asarray(wheel_torque_limit, dtype=np.float64)
            if cap.shape != (4,):
                return self._invalid(yaw_moment)
            cap, has_cap = np.ascontiguousarray(cap), True
        block = np.empty((_k.N_OUT, 4))   # one read-only block, one row per result array
        try:
            status, kf, moment, total, force_total, bits = allocation_step(
                self._consts, self._state, block, cap, has_cap, float(yaw_moment),
                float(front_steer), float(ax), float(ay), float(vx), float(v_ref),
                float(beta_hat), float(g1_norm), float(rear_steer))
        except ZeroDivisionError:  # numba's own check; no divisor reaches 0 with valid params
            raise ZeroDivisionError('float division by zero') from None
        if status != _k.OK:
            if status == _k.ZERO_LOAD:
                raise ZeroDivisionError('float division by zero')
            return self._invalid(yaw_moment)
        block.flags.writeable = False
        torque_a, force_a, fz_a = block[_k.O_TORQUE], block[_k.O_FORCE], block[_k.O_FZ]
        w_a, limit_a = block[_k.O_WEIGHT], block[_k.O_LIMIT]
        at_limit_a = _SATURATION_MASKS[bits].copy()
        at_limit_a.flags.writeable = False
        # Filled in like AllocationResult(...) would, without the per-field
        # object.__setattr__ of the frozen dataclass's __init__ (same fields and values).
        result = object.__new__(AllocationResult)
        result.__dict__.update(
            torque=torque_a, force=force_a, vertical_load=fz_a, kf=kf,
            yaw_moment_demand=float(yaw_moment), yaw_moment_achieved=moment,
            total_force_demand=total, saturated=bits != 0, total_force_achieved=force_total,
            force_limit=limit_a, saturated_wheels=at_limit_a, weights=w_a, valid=True)
        self._last = result
        return result

    def _invalid(self, yaw_moment: float) -> AllocationResult:
        self.invalid_inputs += 1
        zero = np.zeros(4)
        result = AllocationResult(
            torque=zero, force=zero.copy(), vertical_load=np.full(4, np.nan), kf=math.nan,
            yaw_moment_demand=float(yaw_moment), yaw_moment_achieved=0.0,
            total_force_demand=0.0, saturated=False, valid=False)
        self._last = result
        self._state[_k.S_SAT_FORCE:_k.S_SAT_FORCE + 4] = 0.0
        return result


def _pack_constants(vehicle: Any, p: AllocatorParams, period: float) -> FloatArray:
    """The kernel's constant array (allocation_kernel K_*) of a vehicle and parameter set."""
    k = np.zeros(_k.N_CONST)
    k[_k.K_M], k[_k.K_LF], k[_k.K_LR] = vehicle.m, vehicle.lf, vehicle.lr
    k[_k.K_BF], k[_k.K_BR], k[_k.K_R], k[_k.K_H] = vehicle.bf, vehicle.br, vehicle.r, vehicle.h
    k[_k.K_PERIOD] = period
    k[_k.K_KF_ADAPTIVE] = p.kf_mode == 'adaptive'
    k[_k.K_KF0], k[_k.K_KF_MIN], k[_k.K_KF_MAX] = p.kf0, p.kf_min, p.kf_max
    k[_k.K_KF_FIXED] = p.kf_fixed
    k[_k.K_BX_PHYSICAL] = p.bx_convention == 'physical'
    k[_k.K_PAPER_SIGN:_k.K_PAPER_SIGN + 4] = _PAPER_SIGN
    k[_k.K_SPEED_KEEPING] = _SPEED_KEEPING_CODE[p.speed_keeping]
    k[_k.K_K_V], k[_k.K_K_I], k[_k.K_F_R] = p.k_v, p.k_i, p.f_r
    k[_k.K_INTEGRAL_FORCE_MAX] = p.integral_force_max
    b_s = 0.5 * (vehicle.bf + vehicle.br)
    k[_k.K_Q_FORCE] = p.moment_row_weight * (p.force_row_weight * b_s * b_s)
    k[_k.K_Q_MOMENT] = p.moment_row_weight
    k[_k.K_TORQUE_LIMIT], k[_k.K_MU_ROAD] = p.torque_limit, p.mu_road
    k[_k.K_FZ_MIN_FRACTION] = p.fz_min_fraction
    k[_k.K_PASSES] = p.passes
    # The float code this kernel replaced summed with sum(), compensated since CPython 3.12.
    k[_k.K_COMPENSATED_SUM] = sys.version_info >= (3, 12)
    return k
