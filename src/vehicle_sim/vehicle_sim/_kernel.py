"""Numba kernel of the 4WS4WD two-track plant: state derivative, RK4 loop, outputs.

Everything here works on flat float64 arrays so that :func:`advance` can run many fixed steps
in compiled code (the pure-Python wrapper is :mod:`vehicle_sim.plant`). Layouts are given by
the index constants below; per-wheel entries are in ``ftc_common.wheels.WHEELS`` order
(front_left, front_right, rear_left, rear_right), and the kernel learns which wheel is where
from the per-wheel geometry in the parameter vector (``P_WX``, ``P_WY``, ``P_WFRONT``), so it
holds no wheel order of its own.

Model (ISO 8855 frame, docs/equations.md section 0; equation numbers refer to docs/equations.md):

* planar rigid body: m*(vx_dot - r*vy) = sum Fx_body, m*(vy_dot + r*vx) = sum Fy_body + F_d,
  Iz*r_dot = sum (x_i*Fy_body_i - y_i*Fx_body_i) + M_d (moment of a force at (x_i, y_i), the
  general form of eq 3' with the lateral forces kept and rear steering as in 1.2);
* global kinematics X_dot = vx*cos(psi) - vy*sin(psi), Y_dot = vx*sin(psi) + vy*cos(psi);
* wheel spin J_w*omega_dot = T_i - r*Fx_i - f_i*omega_i - r*f_r*Fz_i*tanh(omega_i*r/v_rr)
  (seed 001 eq 4 rows 8-11 with the tyre force taken in the wheel frame; the rolling
  resistance f_r*Fz acts as a moment on the wheel, smoothed around omega = 0);
* vertical loads: eq 29 from lagged body accelerations (first-order lag states), clamped;
* tyres: combined-slip brush (Fiala) model with friction circle, see :func:`tyre_forces`;
* actuators: motor torque lag; angle servos; rear torque mode J_r*d_r_ddot = U_r - B_r*d_r_dot
  - M_Tr (seed 001 eq 4 row 7 + eq 5, M_Tr = k_sa*d_r, k_sa = 0 by default, docs/equations.md 2.1).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ftc_common.actuator_model import servo_accel as _servo

# --- state vector x -------------------------------------------------------------------------
S_X = 0        # [m] global X of the CG
S_Y = 1        # [m] global Y of the CG
S_PSI = 2      # [rad] heading psi_h (continuous, not wrapped)
S_VX = 3       # [m/s] body longitudinal velocity
S_VY = 4       # [m/s] body lateral velocity
S_R = 5        # [rad/s] yaw rate, CCW positive
S_OMEGA = 6    # [rad/s] wheel spin speeds, 4 entries (6..9), WHEELS order
S_DF = 10      # [rad] front road-wheel angle, left positive
S_DF_DOT = 11  # [rad/s] front road-wheel angle rate
S_DR = 12      # [rad] rear actuator angle (= road-wheel angle except under a torque-mode offset)
S_DR_DOT = 13  # [rad/s] rear angle rate
S_TQ = 14      # [N m] motor torque lag states, 4 entries (14..17), healthy-motor torque
S_AXL = 18     # [m/s^2] lagged longitudinal acceleration used for load transfer (eq 29)
S_AYL = 19     # [m/s^2] lagged lateral acceleration used for load transfer (eq 29)
N_STATE = 20

# --- parameter vector p (built by vehicle_sim.plant.pack_params) ----------------------------
P_M = 0          # [kg] mass
P_IZ = 1         # [kg m^2] yaw inertia
P_LF = 2         # [m] CG to front axle
P_LR = 3         # [m] CG to rear axle
P_BF = 4         # [m] front half tread
P_BR = 5         # [m] rear half tread
P_RW = 6         # [m] wheel radius
P_CK = 7         # [-] longitudinal slip stiffness per unit load
P_NLOAD = 8      # [-] cornering-stiffness load exponent
P_H = 9          # [m] CG height
P_JW = 10        # [kg m^2] wheel spin inertia
P_FW = 11        # [N m s/rad] wheel viscous friction
P_FRR = 12       # [-] rolling-resistance coefficient
P_JR = 13        # [kg m^2] rear steering inertia (torque mode)
P_BRD = 14       # [N m s/rad] rear steering damping (torque mode)
P_KSA_R = 15     # [N m/rad] rear aligning stiffness (torque mode)
P_UMAX = 16      # [N m] rear steering torque limit
P_TMAX = 17      # [N m] motor torque limit
P_TAU_M = 18     # [s] motor lag
P_TAU_SF = 19    # [s] front servo lag
P_RATE_F = 20    # [rad/s] front servo rate limit
P_MAX_F = 21     # [rad] front angle hard stop
P_TAU_SR = 22    # [s] rear servo lag
P_RATE_R = 23    # [rad/s] rear servo rate limit
P_MAX_R = 24     # [rad] rear angle hard stop
P_TAU_V = 25     # [s] servo inner velocity loop
P_TAU_LT = 26    # [s] load-transfer acceleration lag
P_VEPS = 27      # [m/s] slip denominator floor
P_MU = 28        # [-] road friction coefficient
P_G = 29         # [m/s^2] gravity
P_FZMIN = 30     # [N] lower clamp of a wheel load
P_VRR = 31       # [m/s] smoothing speed of the rolling-resistance sign
# Per-wheel entries, 4 each, in WHEELS order (so the kernel needs no wheel order of its own):
P_WX = 32        # [m] wheel x in the body frame (+lf front, -lr rear)
P_WY = 36        # [m] wheel y in the body frame (> 0 left wheel, < 0 right wheel)
P_WFRONT = 40    # 1.0 = steered by the front angle, 0.0 = by the rear angle
P_CA0 = 44       # [N/rad] cornering stiffness of the tyre at its static load
P_FZ0 = 48       # [N] static load of the wheel
N_PARAM = 52

# --- input vector u (held over one advance call: zero-order hold) ---------------------------
U_DF = 0     # [rad] front road-wheel angle command
U_DR = 1     # [rad] rear road-wheel angle command (angle mode)
U_UR = 2     # [N m] rear steering torque U_r (torque mode)
U_MODE = 3   # 1.0 = rear torque mode, 0.0 = rear angle mode
U_T = 4      # [N m] motor torque commands, 4 entries (4..7)
N_INPUT = 8

# --- fault table rows (one row per FaultSpec) -----------------------------------------------
F_KIND = 0
F_TARGET = 1   # 0 front / 1 rear for steering kinds, wheel index for motor kinds, 0 body
F_MAG = 2
F_ONSET = 3    # [s]
F_END = 4      # [s], inf = never ends
F_FREQ = 5     # [Hz]
F_LAT = 6      # [N]
N_FAULT_COL = 7

K_FRONT_STEER_GAIN = 0
K_FRONT_STEER_EFFICIENCY = 1
K_STEER_STUCK = 2
K_STEER_OFFSET = 3
K_MOTOR_LOSS = 4
K_MOTOR_DEAD = 5
K_DYNAMIC_INPUT = 6

# --- per-step fault modifiers ---------------------------------------------------------------
M_FGAIN = 0    # front angle-command multiplier (gain x efficiency)
M_FOFF = 1     # [rad] front angle-command offset
M_ROFF = 2     # [rad] rear offset (angle mode: on the command; torque mode: on the linkage)
M_FSTUCK = 3   # 1.0 = front steering frozen
M_RSTUCK = 4   # 1.0 = rear steering frozen
M_K = 5        # motor torque multipliers, 4 entries (5..8)
N_MODS = 9

# --- auxiliary outputs (filled by every derivative evaluation) ------------------------------
A_FX = 0       # [N] tyre longitudinal forces, wheel frame, 4 entries
A_FY = 4       # [N] tyre lateral forces, wheel frame, 4 entries
A_FZ = 8       # [N] vertical loads, 4 entries
A_ALPHA = 12   # [rad] slip angles, 4 entries
A_KAPPA = 16   # [-] longitudinal slip ratios, 4 entries
A_TDEL = 20    # [N m] delivered motor torques, 4 entries
A_AX = 24      # [m/s^2] body-frame acceleration (specific force) x
A_AY = 25      # [m/s^2] body-frame acceleration (specific force) y
A_DF_CMD = 26  # [rad] front angle command actually applied to the servo (after faults, limit)
A_DR_CMD = 27  # [rad] rear angle command actually applied (angle mode), NaN in torque mode
A_UR = 28      # [N m] rear steering torque actually applied (torque mode), 0 in angle mode
A_MDIST = 29   # [N m] additive yaw moment of dynamic_input faults
A_FDIST = 30   # [N] additive lateral force of dynamic_input faults
A_DR_WHEEL = 31  # [rad] rear road-wheel angle seen by the tyres
A_DF_RATE = 32   # [rad/s] front angle rate (0 while stuck)
A_DR_RATE = 33   # [rad/s] rear angle rate (0 while stuck)
N_AUX = 34


@njit(cache=True)
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def wheel_loads(p: np.ndarray, ax: float, ay: float, out: np.ndarray) -> None:
    """Vertical loads [N] per wheel from body accelerations ax, ay (docs/equations.md eq 29).

    Eq 29 (seed 000 numbering 1 FR, 2 FL, 3 RL, 4 RR): ax > 0 loads the rear axle by
    m*ax*h/l, ay > 0 (left turn) moves {lr, lf}*m*ay*h/(2*b*l) from the left to the right
    wheel of the {front, rear} axle. The transfers are clamped so that every wheel keeps at
    least P_FZMIN; the axle loads are (front, m*g - front) and each lateral transfer is +-, so
    the sum is m*g exactly (up to rounding) even when a clamp is active.
    """
    m = p[P_M]
    g = p[P_G]
    h = p[P_H]
    lf = p[P_LF]
    lr = p[P_LR]
    l = lf + lr  # noqa: E741
    fmin = p[P_FZMIN]
    mg = m * g
    front = _clamp(mg * lr / l - m * ax * h / l, 2.0 * fmin, mg - 2.0 * fmin)
    rear = mg - front
    dff = _clamp(lr * m * ay * h / (2.0 * p[P_BF] * l), -(0.5 * front - fmin), 0.5 * front - fmin)
    dfr = _clamp(lf * m * ay * h / (2.0 * p[P_BR] * l), -(0.5 * rear - fmin), 0.5 * rear - fmin)
    for i in range(4):
        side = 1.0 if p[P_WY + i] > 0.0 else -1.0
        if p[P_WFRONT + i] > 0.5:
            out[i] = 0.5 * front - side * dff
        else:
            out[i] = 0.5 * rear - side * dfr


@njit(cache=True)
def tyre_forces(c_alpha: float, c_kappa: float, mu_fz: float, tan_alpha: float,
                kappa: float) -> tuple[float, float]:
    """Combined-slip brush (Fiala) tyre with friction circle: (Fx, Fy) in the wheel frame [N].

    Pacejka, "Tire and Vehicle Dynamics", 3rd ed. 2012, sec. 3.2 (brush model, parabolic
    pressure, combined slip), in the coupled form of Hindiyeh & Gerdes, ASME J. Dyn. Sys.
    Meas. Control 136 (2014) 051015, eqs 3-5, with equal static and sliding friction and
    practical slips (kappa, tan(alpha)). Normalised slip u = |(C_k*kappa, C_a*tan a)|/(mu*Fz);
    |F| = mu*Fz*(u - u^2/3 + u^3/27) for u < 3, mu*Fz beyond (C2-smooth at u = 3), along the
    normalised slip vector. Small slip: Fx = C_k*kappa, Fy = C_a*tan(alpha) ~ C_a*alpha, so
    each axle has Table 1's stiffness at static load (docs/equations.md 1.2, eq 4 with factor 1).
    """
    fx_lin = c_kappa * kappa
    fy_lin = c_alpha * tan_alpha
    u = math.sqrt(fx_lin * fx_lin + fy_lin * fy_lin) / mu_fz
    if u < 3.0:
        scale = 1.0 - u / 3.0 + u * u / 27.0
    else:
        scale = 1.0 / u
    return fx_lin * scale, fy_lin * scale


@njit(cache=True)
def fault_modifiers(t: float, faults: np.ndarray, mods: np.ndarray, act: np.ndarray) -> None:
    """Combine the faults active at time t into ``mods``; ``act[j]`` = 1.0 if row j is active.

    Active means onset <= t < end (FaultSpec.active). Gains/efficiencies and motor factors
    multiply, offsets add, any active stuck fault freezes its axle (docs/equations.md 1.10, 2.8, 4.3).
    """
    mods[M_FGAIN] = 1.0
    mods[M_FOFF] = 0.0
    mods[M_ROFF] = 0.0
    mods[M_FSTUCK] = 0.0
    mods[M_RSTUCK] = 0.0
    for i in range(4):
        mods[M_K + i] = 1.0
    for j in range(faults.shape[0]):
        on = faults[j, F_ONSET] <= t and t < faults[j, F_END]
        act[j] = 1.0 if on else 0.0
        if not on:
            continue
        kind = int(faults[j, F_KIND])
        target = int(faults[j, F_TARGET])
        mag = faults[j, F_MAG]
        if kind == K_FRONT_STEER_GAIN or kind == K_FRONT_STEER_EFFICIENCY:
            mods[M_FGAIN] *= mag
        elif kind == K_STEER_STUCK:
            mods[M_FSTUCK if target == 0 else M_RSTUCK] = 1.0
        elif kind == K_STEER_OFFSET:
            mods[M_FOFF if target == 0 else M_ROFF] += mag
        elif kind == K_MOTOR_LOSS:
            mods[M_K + target] *= mag
        elif kind == K_MOTOR_DEAD:
            mods[M_K + target] = 0.0


@njit(cache=True)
def derivative(x: np.ndarray, t: float, p: np.ndarray, u: np.ndarray, mods: np.ndarray,
               faults: np.ndarray, act: np.ndarray, dx: np.ndarray, aux: np.ndarray) -> None:
    """State derivative dx = f(x, u, t) with fault modifiers; also fills ``aux``."""
    m = p[P_M]
    rw = p[P_RW]
    mu = p[P_MU]
    veps = p[P_VEPS]
    nload = p[P_NLOAD]
    torque_mode = u[U_MODE] > 0.5

    psi = x[S_PSI]
    vx = x[S_VX]
    vy = x[S_VY]
    r = x[S_R]
    df = x[S_DF]
    dr_wheel = x[S_DR] + (mods[M_ROFF] if torque_mode else 0.0)
    cf = math.cos(df)
    sf = math.sin(df)
    cr = math.cos(dr_wheel)
    sr = math.sin(dr_wheel)

    wheel_loads(p, x[S_AXL], x[S_AYL], aux[A_FZ:A_FZ + 4])

    sum_fx = 0.0
    sum_fy = 0.0
    mz = 0.0
    for i in range(4):
        xi = p[P_WX + i]
        yi = p[P_WY + i]
        if p[P_WFRONT + i] > 0.5:
            c = cf
            s = sf
        else:
            c = cr
            s = sr
        ca0 = p[P_CA0 + i]
        fz0 = p[P_FZ0 + i]
        fz = aux[A_FZ + i]
        vxi = vx - r * yi
        vyi = vy + r * xi
        v_long = vxi * c + vyi * s
        v_lat = -vxi * s + vyi * c
        den = max(abs(v_long), veps)
        omega = x[S_OMEGA + i]
        kappa = (omega * rw - v_long) / den
        tan_alpha = -v_lat / den  # alpha > 0 gives Fy > 0 (docs/equations.md eq 5 convention)
        c_alpha = ca0 * (fz / fz0) ** nload
        fxw, fyw = tyre_forces(c_alpha, p[P_CK] * fz, mu * fz, tan_alpha, kappa)
        fxb = fxw * c - fyw * s
        fyb = fxw * s + fyw * c
        sum_fx += fxb
        sum_fy += fyb
        mz += xi * fyb - yi * fxb
        t_del = mods[M_K + i] * x[S_TQ + i]
        rolling = rw * p[P_FRR] * fz * math.tanh(omega * rw / p[P_VRR])
        dx[S_OMEGA + i] = (t_del - rw * fxw - p[P_FW] * omega - rolling) / p[P_JW]
        tq_cmd = _clamp(u[U_T + i], -p[P_TMAX], p[P_TMAX])
        dx[S_TQ + i] = (tq_cmd - x[S_TQ + i]) / p[P_TAU_M]
        aux[A_FX + i] = fxw
        aux[A_FY + i] = fyw
        aux[A_ALPHA + i] = math.atan(tan_alpha)
        aux[A_KAPPA + i] = kappa
        aux[A_TDEL + i] = t_del

    m_dist = 0.0
    f_dist = 0.0
    for j in range(faults.shape[0]):
        if act[j] > 0.0 and int(faults[j, F_KIND]) == K_DYNAMIC_INPUT:
            wave = math.sin(2.0 * math.pi * faults[j, F_FREQ] * (t - faults[j, F_ONSET]))
            m_dist += faults[j, F_MAG] * wave
            f_dist += faults[j, F_LAT] * wave

    ax = sum_fx / m
    ay = (sum_fy + f_dist) / m
    dx[S_X] = vx * math.cos(psi) - vy * math.sin(psi)
    dx[S_Y] = vx * math.sin(psi) + vy * math.cos(psi)
    dx[S_PSI] = r
    dx[S_VX] = ax + r * vy
    dx[S_VY] = ay - r * vx
    dx[S_R] = (mz + m_dist) / p[P_IZ]
    dx[S_AXL] = (ax - x[S_AXL]) / p[P_TAU_LT]
    dx[S_AYL] = (ay - x[S_AYL]) / p[P_TAU_LT]

    # Front: angle servo on the faulty command (gain/efficiency x command + offset, limited).
    if mods[M_FSTUCK] > 0.0:
        dx[S_DF] = 0.0
        dx[S_DF_DOT] = 0.0
        aux[A_DF_CMD] = df
    else:
        tgt = _clamp(mods[M_FGAIN] * u[U_DF] + mods[M_FOFF], -p[P_MAX_F], p[P_MAX_F])
        dx[S_DF] = x[S_DF_DOT]
        dx[S_DF_DOT] = _servo(df, x[S_DF_DOT], tgt, p[P_TAU_SF], p[P_RATE_F], p[P_TAU_V])
        aux[A_DF_CMD] = tgt

    # Rear: frozen, torque-driven (seed 001 eq 4 row 7) or angle servo.
    dr = x[S_DR]
    ur = _clamp(u[U_UR], -p[P_UMAX], p[P_UMAX]) if torque_mode else 0.0
    aux[A_UR] = ur
    if mods[M_RSTUCK] > 0.0:
        dx[S_DR] = 0.0
        dx[S_DR_DOT] = 0.0
        aux[A_DR_CMD] = math.nan if torque_mode else dr
    elif torque_mode:
        dx[S_DR] = x[S_DR_DOT]
        acc = (ur - p[P_BRD] * x[S_DR_DOT] - p[P_KSA_R] * dr) / p[P_JR]
        # Hard stop: at the limit and pushing outwards, the stop takes the torque.
        if (dr >= p[P_MAX_R] and acc > 0.0) or (dr <= -p[P_MAX_R] and acc < 0.0):
            acc = 0.0
        dx[S_DR_DOT] = acc
        aux[A_DR_CMD] = math.nan
    else:
        tgt = _clamp(u[U_DR] + mods[M_ROFF], -p[P_MAX_R], p[P_MAX_R])
        dx[S_DR] = x[S_DR_DOT]
        dx[S_DR_DOT] = _servo(dr, x[S_DR_DOT], tgt, p[P_TAU_SR], p[P_RATE_R], p[P_TAU_V])
        aux[A_DR_CMD] = tgt

    aux[A_AX] = ax
    aux[A_AY] = ay
    aux[A_MDIST] = m_dist
    aux[A_FDIST] = f_dist
    aux[A_DR_WHEEL] = dr_wheel
    aux[A_DF_RATE] = dx[S_DF]
    aux[A_DR_RATE] = dx[S_DR]


@njit(cache=True)
def _hard_stop(x: np.ndarray, i_angle: int, i_rate: int, limit: float) -> None:
    """Inelastic end stop: clamp the angle, drop a rate that points further out."""
    if x[i_angle] > limit:
        x[i_angle] = limit
        if x[i_rate] > 0.0:
            x[i_rate] = 0.0
    elif x[i_angle] < -limit:
        x[i_angle] = -limit
        if x[i_rate] < 0.0:
            x[i_rate] = 0.0


@njit(cache=True)
def advance(x: np.ndarray, k0: int, n_steps: int, dt: float, p: np.ndarray, u: np.ndarray,
            faults: np.ndarray) -> bool:
    """Integrate ``n_steps`` classical RK4 steps of length dt in place, inputs held (ZOH).

    Returns True if the final state is finite.

    Step k runs from t_k = k*dt to t_(k+1); it uses the faults active at t_k (so a fault acts
    from the first step whose start time is >= onset_s) and evaluates the dynamic_input sine at
    each RK4 stage time. Times are k*dt from the integer step counter, never accumulated, so
    splitting a run into chunks gives bit-identical results.
    """
    nf = faults.shape[0]
    act = np.zeros(nf)
    mods = np.empty(N_MODS)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    half = 0.5 * dt
    sixth = dt / 6.0
    for j in range(n_steps):
        t = (k0 + j) * dt
        fault_modifiers(t, faults, mods, act)
        if mods[M_FSTUCK] > 0.0:
            x[S_DF_DOT] = 0.0
        if mods[M_RSTUCK] > 0.0:
            x[S_DR_DOT] = 0.0
        derivative(x, t, p, u, mods, faults, act, k1, aux)
        for i in range(N_STATE):
            tmp[i] = x[i] + half * k1[i]
        derivative(tmp, t + half, p, u, mods, faults, act, k2, aux)
        for i in range(N_STATE):
            tmp[i] = x[i] + half * k2[i]
        derivative(tmp, t + half, p, u, mods, faults, act, k3, aux)
        for i in range(N_STATE):
            tmp[i] = x[i] + dt * k3[i]
        derivative(tmp, t + dt, p, u, mods, faults, act, k4, aux)
        for i in range(N_STATE):
            x[i] += sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        _hard_stop(x, S_DF, S_DF_DOT, p[P_MAX_F])
        _hard_stop(x, S_DR, S_DR_DOT, p[P_MAX_R])
    for i in range(N_STATE):
        if not math.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def outputs(x: np.ndarray, k: int, dt: float, p: np.ndarray, u: np.ndarray,
            faults: np.ndarray, aux: np.ndarray) -> None:
    """Fill ``aux`` for state x at t = k*dt with inputs u and the faults active at t.

    x is not changed; a stuck fault that starts at t is reported as the next step will see
    it (rate 0).
    """
    nf = faults.shape[0]
    act = np.zeros(nf)
    mods = np.empty(N_MODS)
    dx = np.empty(N_STATE)
    xs = x.copy()
    t = k * dt
    fault_modifiers(t, faults, mods, act)
    if mods[M_FSTUCK] > 0.0:
        xs[S_DF_DOT] = 0.0
    if mods[M_RSTUCK] > 0.0:
        xs[S_DR_DOT] = 0.0
    derivative(xs, t, p, u, mods, faults, act, dx, aux)


# --- Plant.truth and Plant.advance in one call each ------------------------------------------
# Plant.truth's buffer: the aux outputs (A_*), then the wheel spin speeds (its arrays are
# disjoint 4-slices of it).
T_OMEGA = N_AUX   # [rad/s] wheel spin speeds, 4 entries
N_TRUTH = N_AUX + 4

# advance_held's result codes
ADVANCED = 0             # inputs stored, state advanced (or n_steps = 0) and finite
INPUTS_NOT_FINITE = 1    # nothing changed: a command is NaN or infinite
STATE_NOT_FINITE = 2     # inputs stored, state advanced and no longer finite


@njit(cache=True)
def wrap_angle(angle: float) -> float:
    """``ftc_common.angles.wrap_angle``: angle [rad] wrapped to (-pi, pi] (docs/equations.md
    section 0). Same expression; numba's float ``%`` is Python's (floored, fmod-based)."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@njit(cache=True)
def py_atan2(y: float, x: float) -> float:
    """``math.atan2`` as CPython evaluates it: its own NaN, infinity and zero cases (those
    values, e.g. 0.75*pi, not the C library's), else the C library's atan2 (as numba's)."""
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if math.isinf(y):
        if math.isinf(x):
            return math.copysign(0.25 * math.pi if x > 0.0 else 0.75 * math.pi, y)
        return math.copysign(0.5 * math.pi, y)
    if math.isinf(x) or y == 0.0:
        return math.copysign(0.0 if math.copysign(1.0, x) == 1.0 else math.pi, y)
    return math.atan2(y, x)


@njit(cache=True)
def _two_product(x: float, y: float) -> tuple[float, float]:
    """(x*y rounded, its exact error): Dekker's product with Veltkamp's split, the value
    CPython's dl_mul gets from fma(x, y, -x*y) (the error is unique)."""
    z = x * y
    t = 134217729.0 * x     # 2**27 + 1
    xh = t - (t - x)
    xl = x - xh
    t = 134217729.0 * y
    yh = t - (t - y)
    yl = y - yh
    return z, ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@njit(cache=True)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` as CPython evaluates it (Modules/mathmodule.c vector_norm:
    lossless scaling by a power of two, exact squares, compensated sums and a differential
    correction of the root), not the C library's hypot that numba calls, which differs from
    it in the last bit now and then. The exact squares are Dekker's (3.11's dl_mul; 3.12's
    fma gives the same error term). Equal to math.hypot whenever the larger magnitude is a
    normal float (tested); when both are subnormal (below 2.2e-308) this takes 3.12's
    rescaling, from which 3.11's differs in the last bit for some pairs."""
    ax = abs(x)
    ay = abs(y)
    if math.isnan(x) or math.isnan(y):
        return math.inf if (math.isinf(x) or math.isinf(y)) else math.nan
    top = ax if ax > ay else ay
    if math.isinf(top) or top == 0.0:
        return top
    post = 1.0
    _, max_e = math.frexp(top)
    if max_e < -1023:       # subnormal: scaled to normal first
        dbl_min = 2.2250738585072014e-308
        ax /= dbl_min
        ay /= dbl_min
        top /= dbl_min
        post = dbl_min
        _, max_e = math.frexp(top)
    scale = math.ldexp(1.0, -max_e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for v in (ax, ay):
        xs = v * scale
        hi, lo = _two_product(xs, xs)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return post * (h / scale)


@njit(cache=True)
def truth_outputs(x: np.ndarray, k: int, dt: float, p: np.ndarray, u: np.ndarray,
                  faults: np.ndarray, buf: np.ndarray
                  ) -> tuple[float, float, float, float, float, float, float, float, float,
                             float, float, float, float, float, float, float, float, float,
                             float, bool]:
    """:func:`outputs` at t = k*dt into ``buf[:N_AUX]``, the wheel speeds into
    ``buf[T_OMEGA:]``, and the scalars of ``vehicle_sim.plant.PlantTruth`` but the speed:
    (t, x, y, wrapped heading, vx, vy, yaw rate, sideslip atan2(vy, vx), ax, ay, front angle,
    front rate, rear road-wheel angle, rear rate, front command applied, rear command applied,
    rear torque applied, yaw-moment disturbance, lateral-force disturbance, torque mode)."""
    outputs(x, k, dt, p, u, faults, buf[:N_AUX])
    for i in range(4):
        buf[T_OMEGA + i] = x[S_OMEGA + i]
    vx = x[S_VX]
    vy = x[S_VY]
    return (k * dt, x[S_X], x[S_Y], wrap_angle(x[S_PSI]), vx, vy, x[S_R], py_atan2(vy, vx),
            buf[A_AX], buf[A_AY], x[S_DF], buf[A_DF_RATE], buf[A_DR_WHEEL], buf[A_DR_RATE],
            buf[A_DF_CMD], buf[A_DR_CMD], buf[A_UR], buf[A_MDIST], buf[A_FDIST],
            u[U_MODE] > 0.5)


@njit(cache=True)
def advance_held(x: np.ndarray, k0: int, n_steps: int, dt: float, p: np.ndarray,
                 u: np.ndarray, faults: np.ndarray, front_steer: float, rear_steer: float,
                 rear_steer_torque: float, mode: float, wheel_torque: np.ndarray) -> int:
    """Store the commands in ``u`` (layout ``U_*``; ``wheel_torque`` has 4 entries) and
    :func:`advance` n_steps >= 0 steps with them held; a code: ADVANCED, INPUTS_NOT_FINITE
    (then u and x are unchanged) or STATE_NOT_FINITE."""
    if not (math.isfinite(front_steer) and math.isfinite(rear_steer)
            and math.isfinite(rear_steer_torque)):
        return INPUTS_NOT_FINITE
    for i in range(4):
        if not math.isfinite(wheel_torque[i]):
            return INPUTS_NOT_FINITE
    u[U_DF] = front_steer
    u[U_DR] = rear_steer
    u[U_UR] = rear_steer_torque
    u[U_MODE] = mode
    for i in range(4):
        u[U_T + i] = wheel_torque[i]
    if n_steps == 0:
        return ADVANCED
    return ADVANCED if advance(x, k0, n_steps, dt, p, u, faults) else STATE_NOT_FINITE

