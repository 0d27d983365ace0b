"""Numba kernel of the torque allocator's period step, seed 000 eqs 23-32.

:class:`ftc_allocator.allocation.TorqueAllocator` owns the state and constant arrays laid out
by the index constants below and calls :func:`allocation_step` once per control period; the
kernel is plain njit code (float64 arrays and scalars only), so a compiled period loop can call
it too. The equations and options are those of :mod:`ftc_allocator.allocation`'s docstring
(docs/equations.md 1.8, 1.9); their readable numpy forms are that module's functions
(:func:`~ftc_allocator.allocation.vertical_loads`, ``weights``, ``adaptive_kf``, ``bx_row``,
``force_row``, ``allocate_augmented``, ``load_proportional_split``,
``allocate_with_limits``). The arithmetic is written out in the same order as the module's
former float-list step (Python's ``min``/``max`` and ``sum`` included), so the results are
the same to the last bit.
"""
from __future__ import annotations

import math

from ftc_common.vehicle import G_ACC
from numba import njit
import numpy as np

#: |Fx| above limit*(1 + SAT_TOL) + SAT_ABS counts as over the limit (rounding only).
SAT_TOL = 1e-9
SAT_ABS = 1e-9

# --- state array (float64, N_STATE entries, mutated in place) --------------------------------
S_INTEGRAL = 0   # [m] speed integral int(v_ref - vx) dt (anti-windup applied)
S_SAT_FORCE = 1  # [N] Fx_i of the wheels at their limit in the last valid result, else 0 (1..4)
N_STATE = 5

# --- constant array (float64, N_CONST entries, packed once per parameter set) ----------------
K_M = 0          # [kg] vehicle mass
K_LF = 1         # [m] CG to front axle
K_LR = 2         # [m] CG to rear axle
K_BF = 3         # [m] front half tread
K_BR = 4         # [m] rear half tread
K_R = 5          # [m] wheel radius
K_H = 6          # [m] CG height
K_PERIOD = 7     # [s] control period
K_KF_ADAPTIVE = 8  # 1: kf of eq 32', 0: K_KF_FIXED
K_KF0 = 9        # eq 32' numerator
K_KF_MIN = 10    # eq 32' lower clamp
K_KF_MAX = 11    # eq 32' upper clamp
K_KF_FIXED = 12  # kf of kf_mode 'fixed'
K_BX_PHYSICAL = 13  # 1: row (3'), 0: 'paper_literal' row (3)
K_PAPER_SIGN = 14  # (-1)^n of the seed 000 wheel number n, WHEELS order, 4 entries (14..17)
K_SPEED_KEEPING = 18  # SK_AUGMENTED | SK_LOAD_PROPORTIONAL | SK_NONE
K_K_V = 19       # [1/s] speed P gain
K_K_I = 20       # [1/s^2] speed I gain
K_INTEGRAL_FORCE_MAX = 21  # [N] clamp of m*k_i*int(e)
K_F_R = 22       # [-] rolling-resistance feed-forward
K_Q_FORCE = 23   # Q of the total-force row: moment_row_weight*(force_row_weight*b_s^2)
K_Q_MOMENT = 24  # Q of the moment row: moment_row_weight
K_TORQUE_LIMIT = 25  # [N m] T_max per motor
K_MU_ROAD = 26   # [-] |Fx_i| <= mu_road*Fz_i
K_FZ_MIN_FRACTION = 27  # [-] Fz_i >= fz_min_fraction*m*g/4
K_PASSES = 28    # solves of the saturate/re-solve loop
K_COMPENSATED_SUM = 29  # 1: sums as CPython >= 3.12's sum() (Neumaier), 0: left to right
N_CONST = 30

SK_AUGMENTED = 0
SK_LOAD_PROPORTIONAL = 1
SK_NONE = 2

# --- result block (float64, (N_OUT, 4), one row per per-wheel result, WHEELS order) ----------
O_TORQUE = 0     # [N m] T_i = r*Fx_i
O_FORCE = 1      # [N] Fx_i
O_FZ = 2         # [N] Fz_i (eq 29, clamped)
O_WEIGHT = 3     # [-] w_i (eq 31)
O_LIMIT = 4      # [N] |Fx_i| limit
N_OUT = 5

# --- scratch block of allocation_step (float64, (N_WORK, 4)) ----------------------------------
W_FR = 0         # total-force row cos(delta_i)
W_BX = 1         # yaw-moment row Bx
W_W_INV = 2      # 1/w_i
W_FREE = 3       # 1: wheel free in the current pass, 0: fixed (saturated or dead)
N_WORK = 4

# --- status returned by allocation_step --------------------------------------------------------
OK = 0
INVALID_INPUT = 1  # non-finite input: nothing computed, S_SAT_FORCE cleared
ZERO_LOAD = 2      # a wheel load Fz_i = 0 (fz_min_fraction = 0): w_i = m*g/(4*Fz_i) undefined


@njit(cache=True)
def _min(a: float, b: float) -> float:
    """Python's ``min(a, b)``: a unless b < a (NaN and signed zeros as the builtin)."""
    return b if b < a else a


@njit(cache=True)
def _max(a: float, b: float) -> float:
    """Python's ``max(a, b)``: a unless b > a."""
    return b if b > a else a


@njit(cache=True)
def _sum_add(total: float, comp: float, x: float, compensated: bool) -> tuple[float, float]:
    """Add x to a running ``sum()`` of floats started at 0: left to right (CPython < 3.12) or
    with CPython 3.12's Neumaier compensation ``comp`` (finish with :func:`_sum_end`)."""
    t = total + x
    if compensated:
        if abs(total) >= abs(x):
            comp += (total - t) + x
        else:
            comp += (x - t) + total
    return t, comp


@njit(cache=True)
def _sum_end(total: float, comp: float) -> float:
    """Result of a :func:`_sum_add` sum (CPython adds a finite, non-zero compensation)."""
    return total + comp if comp != 0.0 and math.isfinite(comp) else total


@njit(cache=True)
def _solve2(g00: float, g01: float, g10: float, g11: float, v0: float,
            v1: float) -> tuple[float, float]:
    """[g00 g01; g10 g11]^-1*[v0, v1] by LU with partial pivoting (as LAPACK's gesv)."""
    if abs(g10) > abs(g00):  # pivot on the larger first-column entry
        g00, g01, g10, g11, v0, v1 = g10, g11, g00, g01, v1, v0
    ratio = g10 / g00
    z1 = (v1 - ratio * v0) / (g11 - ratio * g01)
    return (v0 - g01 * z1) / g00, z1


@njit(cache=True)
def _solve_free(k: np.ndarray, work: np.ndarray, fz: np.ndarray, force: np.ndarray,
                kf: float, v0: float, v1: float) -> None:
    """
    Forces of the free wheels (work[W_FREE] != 0) for the demand (v0, v1), written to
    ``force``: the augmented minimiser W^-1*Ba'*(kf/(1-kf)*Q^-1 + Ba*W^-1*Ba')^-1*v
    (docs/equations.md 1.8 "Speed keeping"; one row Bx: (27) with q_M), or eq 30's split of v0
    plus that moment allocation of v1 ('load_proportional'). For 'none', v0 is DeltaMz.
    """
    mode = int(k[K_SPEED_KEEPING])
    ridge = kf / (1.0 - kf)
    w_inv = work[W_W_INV]
    free = work[W_FREE]
    bx = work[W_BX]
    if mode == SK_AUGMENTED:
        fr = work[W_FR]
        g00 = g01 = g10 = g11 = 0.0
        for i in range(4):  # (Ba*W^-1)*Ba'
            if free[i] != 0.0:
                a, b, wi = fr[i], bx[i], w_inv[i]
                aw, bw = a * wi, b * wi
                g00 += aw * a
                g01 += aw * b
                g10 += bw * a
                g11 += bw * b
        z0, z1 = _solve2(g00 + ridge / k[K_Q_FORCE], g01, g10, g11 + ridge / k[K_Q_MOMENT],
                         v0, v1)
        for i in range(4):
            if free[i] != 0.0:
                force[i] = w_inv[i] * (fr[i] * z0 + bx[i] * z1)
        return
    moment = v1 if mode == SK_LOAD_PROPORTIONAL else v0
    g00 = 0.0
    for i in range(4):
        if free[i] != 0.0:
            g00 += bx[i] * w_inv[i] * bx[i]
    z0 = moment / (g00 + ridge / k[K_Q_MOMENT])
    if mode == SK_LOAD_PROPORTIONAL:
        fz_sum, comp = 0.0, 0.0
        compensated = k[K_COMPENSATED_SUM] != 0.0
        for i in range(4):
            if free[i] != 0.0:
                fz_sum, comp = _sum_add(fz_sum, comp, fz[i], compensated)
        fz_sum = _sum_end(fz_sum, comp)
        for i in range(4):
            if free[i] != 0.0:
                force[i] = fz[i] / fz_sum * v0 + w_inv[i] * (bx[i] * z0)
    else:
        for i in range(4):
            if free[i] != 0.0:
                force[i] = w_inv[i] * (bx[i] * z0)


@njit(cache=True)
def allocation_step(k: np.ndarray, state: np.ndarray, out: np.ndarray, cap: np.ndarray,
                    has_cap: bool, yaw_moment: float, front_steer: float, ax: float, ay: float,
                    vx: float, v_ref: float, beta_hat: float, g1_norm: float,
                    rear_steer: float) -> tuple[int, float, float, float, float, int]:
    """
    One control period of the allocation (step 7 of docs/equations.md 1.9): Fz (29), W (31),
    kf (32' or fixed), Bx (3' or 3), the speed-keeping force with its integral (1.8 "Speed
    keeping"), the limits and the saturate/re-solve passes (1.8 "Actuator limits").

    ``k`` is the constant array, ``state`` the state array; the per-wheel results are written
    to ``out`` (N_OUT, 4) rows O_*. ``cap`` holds per-wheel |T_i| caps [N m] combined with
    K_TORQUE_LIMIT by min when ``has_cap``.

    :returns: (status, kf, Bx*Fx [N m], total-force demand [N], sum cos(delta_i)*Fx_i [N],
        bit i set when wheel i ended at its non-zero limit). With status INVALID_INPUT (a
        non-finite input, beta_hat and g1_norm excepted, or cap) ``out`` is untouched, the
        speed integral kept and S_SAT_FORCE cleared; with ZERO_LOAD ``out`` holds only the
        loads and the state is unchanged.
    """
    isfinite = math.isfinite
    finite = (isfinite(yaw_moment) and isfinite(front_steer) and isfinite(ax)
              and isfinite(ay) and isfinite(vx) and isfinite(v_ref) and isfinite(rear_steer))
    if finite and has_cap:
        for i in range(4):
            finite = finite and isfinite(cap[i])
    if not finite:
        for i in range(4):
            state[S_SAT_FORCE + i] = 0.0
        return INVALID_INPUT, math.nan, 0.0, 0.0, 0.0, 0
    m, lf, lr, bf, br, r, h = k[K_M], k[K_LF], k[K_LR], k[K_BF], k[K_BR], k[K_R], k[K_H]
    fz = out[O_FZ]
    w = out[O_WEIGHT]
    limit = out[O_LIMIT]
    force = out[O_FORCE]

    # eq 29 with the wheel-lift clamp on the transfers (allocation.vertical_loads)
    wheelbase = lf + lr
    mg = m * G_ACC
    fmin = k[K_FZ_MIN_FRACTION] * mg / 4.0
    front = _min(_max(mg * lr / wheelbase - m * ax * h / wheelbase, 2.0 * fmin),
                 mg - 2.0 * fmin)
    rear = mg - front
    d_front = lr * m * ay * h / (2.0 * bf * wheelbase)
    d_rear = lf * m * ay * h / (2.0 * br * wheelbase)
    d_front = _min(_max(d_front, -(0.5 * front - fmin)), 0.5 * front - fmin)
    d_rear = _min(_max(d_rear, -(0.5 * rear - fmin)), 0.5 * rear - fmin)
    fz[0] = 0.5 * front - d_front
    fz[1] = 0.5 * front + d_front
    fz[2] = 0.5 * rear - d_rear
    fz[3] = 0.5 * rear + d_rear
    for i in range(4):
        if fz[i] == 0.0:
            return ZERO_LOAD, math.nan, 0.0, 0.0, 0.0, 0

    work = np.empty((N_WORK, 4))
    w_inv = work[W_W_INV]
    for i in range(4):
        w[i] = mg / (4.0 * fz[i])  # eq 31
        w_inv[i] = 1.0 / w[i]
    if k[K_KF_ADAPTIVE] != 0.0:  # eq 32' (allocation.adaptive_kf)
        product = abs(beta_hat) * abs(g1_norm)
        if not isfinite(product):
            kf = k[K_KF_MAX]
        else:
            kf = _min(_max(k[K_KF0] / _max(product, 1e-9), k[K_KF_MIN]), k[K_KF_MAX])
    else:
        kf = k[K_KF_FIXED]
    bx = work[W_BX]
    fr = work[W_FR]
    if k[K_BX_PHYSICAL] != 0.0:  # (3'): x_i*sin(delta_i) - y_i*cos(delta_i)
        sf, cf = math.sin(front_steer), math.cos(front_steer)
        sr, cr = math.sin(rear_steer), math.cos(rear_steer)
        bx[0] = lf * sf - bf * cf
        bx[1] = lf * sf + bf * cf
        bx[2] = -lr * sr - br * cr
        bx[3] = -lr * sr + br * cr
    else:  # (3): (-1)^n*b_s*cos(delta_f) + lf*sin(delta_f)
        c, sn = math.cos(front_steer), math.sin(front_steer)
        lf_s = lf * sn
        bx[0] = k[K_PAPER_SIGN] * bf * c + lf_s
        bx[1] = k[K_PAPER_SIGN + 1] * bf * c + lf_s
        bx[2] = k[K_PAPER_SIGN + 2] * br * c + lf_s
        bx[3] = k[K_PAPER_SIGN + 3] * br * c + lf_s
    cf, cr = math.cos(front_steer), math.cos(rear_steer)
    fr[0] = cf
    fr[1] = cf
    fr[2] = cr
    fr[3] = cr

    # speed integral with clamping and conditional integration [proposed]
    mode = int(k[K_SPEED_KEEPING])
    k_i = k[K_K_I]
    error = v_ref - vx
    if k_i <= 0.0 or mode == SK_NONE:
        state[S_INTEGRAL] = 0.0
    else:
        hold = False
        for i in range(4):
            hold = hold or state[S_SAT_FORCE + i] * error > 0.0
        if not hold:
            bound = k[K_INTEGRAL_FORCE_MAX] / (m * k_i)
            state[S_INTEGRAL] = _min(_max(state[S_INTEGRAL] + error * k[K_PERIOD], -bound),
                                     bound)
    if mode == SK_NONE:
        total = 0.0
    else:  # allocation.speed_force_demand
        total = m * k[K_K_V] * (v_ref - vx) + k[K_F_R] * m * G_ACC \
            + m * k_i * state[S_INTEGRAL]

    t_max = k[K_TORQUE_LIMIT]
    mu_road = k[K_MU_ROAD]
    for i in range(4):
        t = _min(t_max, abs(cap[i])) if has_cap else t_max
        limit[i] = _min(t / r, mu_road * fz[i])

    # saturate and re-solve (allocation.allocate_with_limits); rows [fr; bx] or [bx]
    if mode == SK_NONE:
        row0, d0, row1, d1 = bx, yaw_moment, bx, 0.0
    else:
        row0, d0, row1, d1 = fr, total, bx, yaw_moment
    compensated = k[K_COMPENSATED_SUM] != 0.0
    free = work[W_FREE]
    n_free = 0
    for i in range(4):
        force[i] = 0.0
        free[i] = 1.0 if limit[i] > SAT_ABS else 0.0
        n_free += int(free[i])
    for _ in range(int(k[K_PASSES])):
        if n_free == 0:
            break
        v0, v1 = d0, d1
        if n_free < 4:  # demand less what the fixed wheels deliver
            s0 = c0 = s1 = c1 = 0.0
            for i in range(4):
                if free[i] == 0.0:
                    s0, c0 = _sum_add(s0, c0, row0[i] * force[i], compensated)
                    s1, c1 = _sum_add(s1, c1, row1[i] * force[i], compensated)
            v0 = d0 - _sum_end(s0, c0)
            v1 = d1 - _sum_end(s1, c1)
        _solve_free(k, work, fz, force, kf, v0, v1)
        n_over = 0
        for i in range(4):
            if free[i] != 0.0 and abs(force[i]) > limit[i] * (1.0 + SAT_TOL) + SAT_ABS:
                force[i] = _min(_max(force[i], -limit[i]), limit[i])
                free[i] = 0.0
                n_over += 1
        if n_over == 0:
            break
        n_free -= n_over

    bits = 0
    for i in range(4):
        f, lim = force[i], limit[i]
        f = lim if f > lim else -lim if f < -lim else f
        force[i] = f
        out[O_TORQUE, i] = r * f
        at_limit = lim > SAT_ABS and abs(f) >= lim * (1.0 - SAT_TOL)
        state[S_SAT_FORCE + i] = f if at_limit else 0.0
        if at_limit:
            bits |= 1 << i
    moment = bx[0] * force[0] + bx[1] * force[1] + bx[2] * force[2] + bx[3] * force[3]
    force_total = fr[0] * force[0] + fr[1] * force[1] + fr[2] * force[2] + fr[3] * force[3]
    return OK, kf, moment, total, force_total, bits
