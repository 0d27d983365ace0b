"""Numba kernel of the sliding-mode observer's period step, seed 000 eqs 12-15.

:class:`ftc_observer.smo.SlidingModeObserver` owns the state and constant arrays laid out by
the index constants below and calls :func:`smo_step` once per control period; the kernel is
plain njit code (float64 arrays and scalars only), so a compiled period loop can call it too.
The equations, options and substepping are those of :mod:`ftc_observer.smo`'s docstring
(docs/equations.md 1.5, 1.11); their readable matrix form is
:class:`ftc_observer.smo_reference.MatrixFormObserver`. The arithmetic is written out in the
same order as that module's former float loop, so the results are the same to the last bit.
"""
from __future__ import annotations

import math

from ftc_common.design_model import coefficients_kernel
from numba import njit
import numpy as np

# --- state array (float64, N_STATE entries, mutated in place) --------------------------------
S_X = 0         # x_hat = [beta, gamma, psi, e], 4 entries (0..3)
S_MU = 4        # switching gains mu, 3 entries (4..6)
S_E_PREV = 7    # e_y of the last substep, 3 entries (7..9)
S_Y_PREV = 10   # y of the previous sample, 3 entries (10..12)
S_RHO_PREV = 13  # rho of the previous sample [1/m]
S_REAR_PREV = 14  # rear road-wheel angle of the previous sample [rad]
S_X0 = 15       # initial estimate used by the first sample, 4 entries (15..18)
S_HAS_X0 = 19   # 1: start from S_X0, 0: from [0, y]
S_STARTED = 20  # 0 until the first sample has initialised the estimate
N_STATE = 21

# --- constant array (float64, N_CONST entries, packed once per observer) ---------------------
K_XI1 = 0       # boundary layer xi1, 3 entries (0..2)
K_XI0 = 3       # adaptation threshold xi0, 3 entries (3..5)
K_K = 6         # adaptation gain K = k_bar*dt_sub, 3 entries (6..8)
K_MU_MIN = 9    # mu lower clamp, 3 entries (9..11)
K_MU_MAX = 12   # mu upper clamp, 3 entries (12..14)
K_COMPONENTWISE = 15  # 1: componentwise sat, 0: 'vector_norm'
K_PLESTAN = 16  # 1: eq 15' (Plestan), 0: 'product_crossing'
K_FOH = 17      # 1: 'foh' measurement hold, 0: 'zoh'
K_STEERING_MATCHED = 18  # 1: Gamma[0, 0] = b1/b2, 0: Gamma = C'
K_XI1_NORM = 19  # scalar layer of 'vector_norm'
K_V_MIN = 20    # [m/s] coefficients at max(vx, v_min)
K_SUBSTEPS = 21  # n, Euler substeps per period
K_DT_SUB = 22   # [s] substep period/n
K_DESIGN = 23   # design model m, Iz, lf, lr, Cf, Cr, 6 entries (23..28)
N_CONST = 29


@njit(cache=True)
def smo_step(state: np.ndarray, k: np.ndarray, h: np.ndarray, y0: float, y1: float,
             y2: float, vx: float, rho: float, u0: float, u1: float,
             rear: float) -> tuple[float, float, float, float]:
    """
    One sample of the observer (eq 12 with 13 and 15', substepped; docs/equations.md 1.5):
    updates ``state`` from t_{k-1} to t_k and returns the mean injection over the period,
    H*(y - y_hat) + Gamma*lambda_y [units of x_dot] (4 floats).

    ``k`` is the constant array, ``h`` the (4, 3) output-injection gain of vx's speed bin,
    y = [yaw rate, heading error, lateral offset] at t_k, u = [delta_f, DeltaMz] of t_{k-1},
    ``rear`` the rear road-wheel angle at t_k. The first sample (S_STARTED = 0) only
    initialises the estimate (S_X0 or [0, y]) and returns zeros. The caller checks that all
    inputs are finite.
    """
    if state[S_STARTED] == 0.0:
        if state[S_HAS_X0] != 0.0:
            for i in range(4):
                state[S_X + i] = state[S_X0 + i]
        else:
            state[S_X] = 0.0
            state[S_X + 1] = y0
            state[S_X + 2] = y1
            state[S_X + 3] = y2
        state[S_E_PREV] = state[S_X + 1] - y0
        state[S_E_PREV + 1] = state[S_X + 2] - y1
        state[S_E_PREV + 2] = state[S_X + 3] - y2
        state[S_Y_PREV] = y0
        state[S_Y_PREV + 1] = y1
        state[S_Y_PREV + 2] = y2
        state[S_RHO_PREV] = rho
        state[S_REAR_PREV] = rear
        state[S_STARTED] = 1.0
        return 0.0, 0.0, 0.0, 0.0
    xi1_0, xi1_1, xi1_2 = k[K_XI1], k[K_XI1 + 1], k[K_XI1 + 2]
    xi0_0, xi0_1, xi0_2 = k[K_XI0], k[K_XI0 + 1], k[K_XI0 + 2]
    k0, k1, k2 = k[K_K], k[K_K + 1], k[K_K + 2]
    lo0, lo1, lo2 = k[K_MU_MIN], k[K_MU_MIN + 1], k[K_MU_MIN + 2]
    hi0, hi1, hi2 = k[K_MU_MAX], k[K_MU_MAX + 1], k[K_MU_MAX + 2]
    componentwise = k[K_COMPONENTWISE] != 0.0
    plestan = k[K_PLESTAN] != 0.0
    foh = k[K_FOH] != 0.0
    xi1_norm = k[K_XI1_NORM]
    n = int(k[K_SUBSTEPS])
    dt = k[K_DT_SUB]
    a1, a2, a3, a4, b1, b2, b3, v, b4, b5 = coefficients_kernel(
        k[K_DESIGN], k[K_DESIGN + 1], k[K_DESIGN + 2], k[K_DESIGN + 3], k[K_DESIGN + 4],
        k[K_DESIGN + 5], vx, k[K_V_MIN])
    h00, h01, h02 = h[0, 0], h[0, 1], h[0, 2]
    h10, h11, h12 = h[1, 0], h[1, 1], h[1, 2]
    h20, h21, h22 = h[2, 0], h[2, 1], h[2, 2]
    h30, h31, h32 = h[3, 0], h[3, 1], h[3, 2]
    # Gamma of injection_map(): C' with Gamma[0, 0] = b1/b2 ('steering_matched') or 0
    g00 = b1 / b2 if k[K_STEERING_MATCHED] != 0.0 else 0.0
    # B(c) @ u = [b1*u0, b2*u0 + b3*u1, 0, 0]
    known0 = b1 * u0
    known1 = b2 * u0 + b3 * u1
    yp0, yp1, yp2 = state[S_Y_PREV], state[S_Y_PREV + 1], state[S_Y_PREV + 2]
    rho_p, rear_p = state[S_RHO_PREV], state[S_REAR_PREV]
    # Known rear-steer input (4.3 item 1); skipped when the rear axle does not steer, so a
    # front-steer-only run computes exactly what it did before the argument existed.
    with_rear = rear != 0.0 or rear_p != 0.0
    mu0, mu1, mu2 = state[S_MU], state[S_MU + 1], state[S_MU + 2]
    ep0, ep1, ep2 = state[S_E_PREV], state[S_E_PREV + 1], state[S_E_PREV + 2]
    x0, x1, x2, x3 = state[S_X], state[S_X + 1], state[S_X + 2], state[S_X + 3]
    s0 = s1 = s2 = s3 = 0.0
    e0 = e1 = e2 = 0.0
    dy0, dy1, dy2, drho, drear = y0 - yp0, y1 - yp1, y2 - yp2, rho - rho_p, rear - rear_p
    for j in range(n):
        if foh:
            w = (j + 0.5) / n  # sample at the substep midpoint
            yj0 = yp0 + w * dy0
            yj1 = yp1 + w * dy1
            yj2 = yp2 + w * dy2
            rho_j = rho_p + w * drho
            rear_j = rear_p + w * drear
        else:
            yj0, yj1, yj2, rho_j, rear_j = y0, y1, y2, rho, rear
        e0 = x1 - yj0
        e1 = x2 - yj1
        e2 = x3 - yj2
        # lambda_y of eq 13: componentwise sat (Issue C) or the printed vector-norm form
        if componentwise:  # -mu*clip(e_y/xi1, -1, 1)
            r0, r1, r2 = e0 / xi1_0, e1 / xi1_1, e2 / xi1_2
            l0 = -mu0 * (1.0 if r0 > 1.0 else -1.0 if r0 < -1.0 else r0)
            l1 = -mu1 * (1.0 if r1 > 1.0 else -1.0 if r1 < -1.0 else r1)
            l2 = -mu2 * (1.0 if r2 > 1.0 else -1.0 if r2 < -1.0 else r2)
        else:
            den = max(math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), xi1_norm)
            l0 = -mu0 * e0 / den
            l1 = -mu1 * e1 / den
            l2 = -mu2 * e2 / den
        # injection -(H*e_y) + Gamma*lambda_y
        i0 = -(h00 * e0 + h01 * e1 + h02 * e2) + g00 * l0
        i1 = -(h10 * e0 + h11 * e1 + h12 * e2) + l0
        i2 = -(h20 * e0 + h21 * e1 + h22 * e2) + l1
        i3 = -(h30 * e0 + h31 * e1 + h32 * e2) + l2
        # f(x, rho_j) of eq 11 (design_model.f) + B*u (+ B_rear*d_r) + injection
        f0 = a1 * x0 + a2 * x1
        f1 = a3 * x0 + a4 * x1
        f2 = x1 - v * rho_j
        f3 = v * (x2 + x0)
        if with_rear:
            x0 = x0 + dt * ((f0 + (known0 + b4 * rear_j)) + i0)
            x1 = x1 + dt * ((f1 + (known1 + b5 * rear_j)) + i1)
        else:
            x0 = x0 + dt * ((f0 + known0) + i0)
            x1 = x1 + dt * ((f1 + known1) + i1)
        x2 = x2 + dt * (f2 + i2)
        x3 = x3 + dt * (f3 + i3)
        s0 += i0
        s1 += i1
        s2 += i2
        s3 += i3
        # switching-gain law, eq 15' (Plestan) or eq 15 literal (product crossing)
        m0, m1, m2 = abs(e0), abs(e1), abs(e2)
        if plestan:
            q0, q1, q2 = m0 - xi0_0, m1 - xi0_1, m2 - xi0_2
        else:
            q0 = (m0 - xi0_0) * (abs(ep0) - xi0_0)
            q1 = (m1 - xi0_1) * (abs(ep1) - xi0_1)
            q2 = (m2 - xi0_2) * (abs(ep2) - xi0_2)
        # mu <- clip(mu + K*|e_y|*sgn(q), mu_min, mu_max)
        mu0 = mu0 + k0 * m0 if q0 > 0.0 else mu0 - k0 * m0 if q0 < 0.0 else mu0
        mu1 = mu1 + k1 * m1 if q1 > 0.0 else mu1 - k1 * m1 if q1 < 0.0 else mu1
        mu2 = mu2 + k2 * m2 if q2 > 0.0 else mu2 - k2 * m2 if q2 < 0.0 else mu2
        mu0 = hi0 if mu0 > hi0 else lo0 if mu0 < lo0 else mu0
        mu1 = hi1 if mu1 > hi1 else lo1 if mu1 < lo1 else mu1
        mu2 = hi2 if mu2 > hi2 else lo2 if mu2 < lo2 else mu2
        ep0, ep1, ep2 = e0, e1, e2
    state[S_X], state[S_X + 1], state[S_X + 2], state[S_X + 3] = x0, x1, x2, x3
    state[S_MU], state[S_MU + 1], state[S_MU + 2] = mu0, mu1, mu2
    state[S_E_PREV], state[S_E_PREV + 1], state[S_E_PREV + 2] = e0, e1, e2
    state[S_Y_PREV], state[S_Y_PREV + 1], state[S_Y_PREV + 2] = y0, y1, y2
    state[S_RHO_PREV], state[S_REAR_PREV] = rho, rear
    return s0 / n, s1 / n, s2 / n, s3 / n
