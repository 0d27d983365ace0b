"""Numba kernel of the time-delay fault estimator's period step, seed 000 eq 16.

:class:`ftc_observer.fault_estimator.TimeDelayEstimator` owns the state and constant arrays
laid out by the index constants below and calls :func:`tde_step` once per control period; the
kernel is plain njit code (float64 arrays and scalars only), so a compiled period loop can
call it too. Forms, sample indices, the rear-steer term and the low pass are those of
:mod:`ftc_observer.fault_estimator`'s docstring (docs/equations.md 1.6).
"""
from __future__ import annotations

import math

from ftc_common.design_model import coefficients_kernel
from numba import njit
import numpy as np

# --- state array (float64, N_STATE entries, mutated in place) --------------------------------
S_X1 = 0        # x_hat of the previous sample, 4 entries (0..3)
S_VX1 = 4       # [m/s] vx of the previous sample
S_RHO1 = 5      # [1/m] rho of the previous sample
S_X2 = 6        # x_hat of the sample before it, 4 entries (6..9)
S_REAR1 = 10    # [rad] rear road-wheel angle of the previous sample
S_REAR2 = 11    # [rad] rear road-wheel angle of the sample before it
S_G = 12        # filtered estimate g_hat, 4 entries (12..15); zeros until S_HAS_G
S_HAS_X1 = 16   # 1 once S_X1 holds a sample
S_HAS_X2 = 17   # 1 once S_X2 holds a sample
S_HAS_G = 18    # 1 once an estimate exists (TimeDelayEstimator.ready)
N_STATE = 19

# --- constant array (float64, N_CONST entries, packed once per estimator) --------------------
K_DESIGN = 0    # design model m, Iz, lf, lr, Cf, Cr, 6 entries (0..5)
K_V_MIN = 6     # [m/s] coefficients at max(vx, v_min)
K_PERIOD = 7    # [s] dt of eq 16
K_ALPHA = 8     # low-pass gain 1 - exp(-dt/tau) (1: off)
K_INJECTION = 9  # 1: form 'injection', 0: 'paper'
N_CONST = 10


@njit(cache=True)
def tde_step(state: np.ndarray, k: np.ndarray, x0: float, x1: float, x2: float, x3: float,
             vx: float, rho: float, u0: float, u1: float, rear: float, inj0: float,
             inj1: float, inj2: float, inj3: float) -> bool:
    """
    One sample of eq 16 (docs/equations.md 1.6): x = x_hat_k, vx_k, rho_k, u = u_{k-1}, rear =
    d_r_k and, for form 'injection', inj = ObserverOutput.injection of sample k (ignored by
    'paper'). Updates ``state`` (history and the low-passed g_hat at S_G). Returns False, and
    changes nothing, if an input the form uses is not finite.
    """
    injection = k[K_INJECTION] != 0.0
    isfinite = math.isfinite
    if not (isfinite(x0) and isfinite(x1) and isfinite(x2) and isfinite(x3) and isfinite(u0)
            and isfinite(u1) and isfinite(vx) and isfinite(rho) and isfinite(rear)
            and (not injection or (isfinite(inj0) and isfinite(inj1) and isfinite(inj2)
                                   and isfinite(inj3)))):
        return False
    have_raw = True
    r0 = r1 = r2 = r3 = 0.0
    if injection:
        r0, r1, r2, r3 = inj0, inj1, inj2, inj3
    elif state[S_HAS_X1] != 0.0 and state[S_HAS_X2] != 0.0:
        beta, gam, psi, e = state[S_X1], state[S_X1 + 1], state[S_X1 + 2], state[S_X1 + 3]
        rho1 = state[S_RHO1]
        a1, a2, a3, a4, b1, b2, b3, v, b4, b5 = coefficients_kernel(
            k[K_DESIGN], k[K_DESIGN + 1], k[K_DESIGN + 2], k[K_DESIGN + 3], k[K_DESIGN + 4],
            k[K_DESIGN + 5], state[S_VX1], k[K_V_MIN])
        beta2, gam2, psi2, e2 = state[S_X2], state[S_X2 + 1], state[S_X2 + 2], state[S_X2 + 3]
        dt = k[K_PERIOD]
        # (x1 - x2)/dt - f(x1, rho1, c) - B(c) @ u, B(c) @ u = [b1*u0, b2*u0 + b3*u1, 0, 0]
        r0 = (beta - beta2) / dt - (a1 * beta + a2 * gam) - b1 * u0
        r1 = (gam - gam2) / dt - (a3 * beta + a4 * gam) - (b2 * u0 + b3 * u1)
        r2 = (psi - psi2) / dt - (gam - v * rho1)
        r3 = (e - e2) / dt - v * (psi + beta)
        rear1, rear2 = state[S_REAR1], state[S_REAR2]
        if rear1 != 0.0 or rear2 != 0.0:
            # - B_rear(c)*mean(d_r), B_rear = [b4, b5, 0, 0]
            rear_mean = 0.5 * (rear2 + rear1)
            r0 = r0 - b4 * rear_mean
            r1 = r1 - b5 * rear_mean
    else:
        have_raw = False
    if state[S_HAS_X1] != 0.0:
        for i in range(4):
            state[S_X2 + i] = state[S_X1 + i]
        state[S_HAS_X2] = 1.0
    state[S_X1], state[S_X1 + 1], state[S_X1 + 2], state[S_X1 + 3] = x0, x1, x2, x3
    state[S_VX1], state[S_RHO1] = vx, rho
    state[S_HAS_X1] = 1.0
    state[S_REAR2], state[S_REAR1] = state[S_REAR1], rear
    if have_raw:
        if state[S_HAS_G] == 0.0:
            state[S_G], state[S_G + 1], state[S_G + 2], state[S_G + 3] = r0, r1, r2, r3
            state[S_HAS_G] = 1.0
        else:
            a = k[K_ALPHA]
            state[S_G] += a * (r0 - state[S_G])
            state[S_G + 1] += a * (r1 - state[S_G + 1])
            state[S_G + 2] += a * (r2 - state[S_G + 2])
            state[S_G + 3] += a * (r3 - state[S_G + 3])
    return True
