"""Compiled per-period step of the upper-layer SMC (seed 000 eqs 18-21, docs/equations.md 1.7, 1.9
steps 5-6): :class:`ftc_controller.smc.SlidingModeController` calls :func:`smc_step_kernel`, and
so can other numba code (a fused period loop).

The equations and their reasons are in :mod:`ftc_controller.smc`; this module writes the same
scalar operations, in the same order (IEEE results, no fastmath), on

* ``consts``: the parameters packed once by :func:`pack_constants` (indices ``C_*``);
* ``state``: the controller's state, mutated in place (indices ``S_*``, :func:`new_state`): the
  curvature filter rho_f and the last output (what a non-finite period repeats).

Pure numba and numpy; no ROS imports.
"""
from __future__ import annotations

import math
from typing import Final, TYPE_CHECKING

from ftc_common.design_model import coefficients_kernel, DesignParams
from ftc_common.filters import lag_gain
from numba import njit
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ftc_controller.smc import SmcParams

FloatArray = NDArray[np.float64]

# consts: design model (eq 11), surface matrix k (1.7), switching term (21), reference (1.7),
# limits (1.9 step 6), period
(C_M, C_IZ, C_LF, C_LR, C_CF, C_CR, C_V_MIN, C_K21, C_WN2, C_VECTOR_NORM, C_EPSILON, C_XI2,
 C_EPSILON_1, C_EPSILON_2, C_XI2_1, C_XI2_2, C_LAYER_GAIN_MAX, C_FIXED_FEEDFORWARD,
 C_EXPLICIT, C_TDE_ERROR_BOUND, C_RHO_GAIN, C_PERIOD, C_FRICTION_MARGIN, C_MU_ROAD, C_G,
 C_STEER_LIMIT, C_YAW_MOMENT_LIMIT) = range(27)
N_CONSTANTS: Final[int] = 27

# state: rho_f filter (S_RHO_F valid once S_STARTED = 1), then the last output's fields
(S_STARTED, S_RHO_F, S_FRONT_STEER, S_YAW_MOMENT, S_SURFACE_1, S_SURFACE_2, S_TAU,
 S_REFERENCE_YAW_RATE, S_SATURATED, S_TAU_1, S_TAU_2, S_LAYER_1, S_LAYER_2, S_IN_LAYER,
 S_REFERENCE_YAW_RATE_DOT) = range(15)
N_STATE: Final[int] = 15


def pack_constants(design: DesignParams, params: SmcParams, period: float) -> FloatArray:
    """The kernel's constants of ``design`` (eq 11), ``params`` and the control period [s].
    k21 = 2*zeta*wn, wn^2 and the filter gain 1 - exp(-dt/tau) are evaluated here in Python,
    as the readable form does, so that the kernel's results are its to the last bit."""
    c = np.empty(N_CONSTANTS)
    c[C_M], c[C_IZ], c[C_LF], c[C_LR], c[C_CF], c[C_CR] = (
        design.m, design.Iz, design.lf, design.lr, design.Cf, design.Cr)
    c[C_V_MIN] = params.v_min
    c[C_K21] = 2.0 * params.zeta * params.wn
    c[C_WN2] = params.wn**2
    c[C_VECTOR_NORM] = params.switching == 'vector_norm'
    c[C_EPSILON], c[C_XI2] = params.epsilon, params.xi2
    c[C_EPSILON_1], c[C_EPSILON_2] = params.epsilon_componentwise
    c[C_XI2_1], c[C_XI2_2] = params.xi2_componentwise
    c[C_LAYER_GAIN_MAX] = params.layer_gain_max
    c[C_FIXED_FEEDFORWARD] = params.feedforward == 'fixed'
    c[C_EXPLICIT] = params.explicit_compensation
    c[C_TDE_ERROR_BOUND] = params.tde_error_bound
    c[C_RHO_GAIN] = lag_gain(period, params.rho_filter_tau)
    c[C_PERIOD] = period
    c[C_FRICTION_MARGIN], c[C_MU_ROAD], c[C_G] = params.friction_margin, params.mu_road, params.g
    c[C_STEER_LIMIT], c[C_YAW_MOMENT_LIMIT] = params.steer_limit, params.yaw_moment_limit
    return c


def new_state() -> FloatArray:
    """State after reset: no curvature filter yet, last output all zero (in the layer)."""
    state = np.zeros(N_STATE)
    state[S_IN_LAYER] = 1.0
    return state


@njit(cache=True)
def reference_kernel(consts: FloatArray, state: FloatArray, rho: float, v: float,
                     gamma: float) -> tuple[float, float]:
    """gamma_d (clamped to friction_margin*mu_road*g/v) and gamma_d_dot = v*rho_f_dot from the
    low-passed curvature rho_f (1.7 [proposed]); advances rho_f in ``state``. The first call
    after a reset starts rho_f at the driven curvature gamma/v (clamped), gamma_d_dot = 0."""
    limit = consts[C_FRICTION_MARGIN] * consts[C_MU_ROAD] * consts[C_G] / max(v, consts[C_V_MIN])
    if state[S_STARTED] == 0.0:
        state[S_STARTED] = 1.0
        state[S_RHO_F] = min(max(gamma, -limit), limit) / v
        rho_f_dot = 0.0
    else:
        # Exact discretisation of rho_f_dot = (rho - rho_f)/tau; the increment over dt is
        # used as the derivative so that gamma_d_dot integrates exactly to a curvature step.
        step = consts[C_RHO_GAIN] * (rho - state[S_RHO_F])
        state[S_RHO_F] += step
        rho_f_dot = step / consts[C_PERIOD]
    gamma_d = min(max(v * rho, -limit), limit)
    gamma_d_dot = v * rho_f_dot if abs(v * state[S_RHO_F]) < limit else 0.0
    return gamma_d, gamma_d_dot


@njit(cache=True)
def switching_kernel(consts: FloatArray, s0: float, s1: float, g0: float, g1: float
                     ) -> tuple[float, float, float, float, float, float, bool]:
    """u2 of eq 21 with the widened layer xi2_eff = max(xi2, tau/layer_gain_max), s = [s0, s1],
    g1_hat = [g0, g1]: vector_norm u2 = -tau*s/max(||s||, xi2_eff), tau = ||g1_hat|| + epsilon,
    or componentwise u2_i = -tau_i*sat(s_i/xi2_eff_i), tau_i = |g1_hat_i| + epsilon_i; with
    explicit compensation tau = epsilon + tde_error_bound. Returns (u2_1, u2_2, tau_1, tau_2,
    xi2_eff_1, xi2_eff_2, in_layer)."""
    kmax = consts[C_LAYER_GAIN_MAX]
    explicit = consts[C_EXPLICIT] != 0.0
    if consts[C_VECTOR_NORM] != 0.0:
        tau = (consts[C_EPSILON] + consts[C_TDE_ERROR_BOUND] if explicit
               else math.sqrt(g0 * g0 + g1 * g1) + consts[C_EPSILON])
        xi = max(consts[C_XI2], tau / kmax)
        norm = math.sqrt(s0 * s0 + s1 * s1)
        den = max(norm, xi)
        return -tau * s0 / den, -tau * s1 / den, tau, tau, xi, xi, norm <= xi
    eps0, eps1 = consts[C_EPSILON_1], consts[C_EPSILON_2]
    if explicit:
        tau0, tau1 = eps0 + consts[C_TDE_ERROR_BOUND], eps1 + consts[C_TDE_ERROR_BOUND]
    else:
        tau0, tau1 = abs(g0) + eps0, abs(g1) + eps1
    xi0 = max(consts[C_XI2_1], tau0 / kmax)
    xi1 = max(consts[C_XI2_2], tau1 / kmax)
    u0 = -tau0 * min(max(s0 / xi0, -1.0), 1.0)
    u1 = -tau1 * min(max(s1 / xi1, -1.0), 1.0)
    return u0, u1, tau0, tau1, xi0, xi1, abs(s0) <= xi0 and abs(s1) <= xi1


@njit(cache=True)
def smc_step_kernel(consts: FloatArray, state: FloatArray, beta: float, gamma: float,
                    psi: float, e: float, g0: float, g1: float, vx: float, rho: float,
                    rear: float) -> tuple[float, float, float, float, float, float, bool, float,
                                          float, float, float, bool, float, bool]:
    """One period of :meth:`ftc_controller.smc.SlidingModeController.step` (docs/equations.md
    1.9 steps 5-6) for x_c = [beta, gamma, psi, e], g1_hat = [g0, g1], speed vx, curvature rho
    and measured rear angle ``rear``; advances ``state``.

    Returns (front_steer, yaw_moment, s_1, s_2, tau, reference_yaw_rate, saturated, tau_1,
    tau_2, xi2_eff_1, xi2_eff_2, in_layer, reference_yaw_rate_dot, held). held: an input was
    not finite; the state is untouched and the rest is the last output (zeros before the
    first valid period).
    """
    isfinite = math.isfinite
    if not (isfinite(beta) and isfinite(gamma) and isfinite(psi) and isfinite(e)
            and isfinite(g0) and isfinite(g1)
            and isfinite(vx) and isfinite(rho) and isfinite(rear)):
        return (state[S_FRONT_STEER], state[S_YAW_MOMENT], state[S_SURFACE_1],
                state[S_SURFACE_2], state[S_TAU], state[S_REFERENCE_YAW_RATE],
                state[S_SATURATED] != 0.0, state[S_TAU_1], state[S_TAU_2], state[S_LAYER_1],
                state[S_LAYER_2], state[S_IN_LAYER] != 0.0, state[S_REFERENCE_YAW_RATE_DOT],
                True)
    v_min = consts[C_V_MIN]
    v = max(vx, v_min)
    a1, a2, a3, a4, b1, b2, b3, cvx, b4, b5 = coefficients_kernel(
        consts[C_M], consts[C_IZ], consts[C_LF], consts[C_LR], consts[C_CF], consts[C_CR],
        v, v_min)
    k21, k22 = consts[C_K21], consts[C_WN2] / v                      # surface_matrix()
    gamma_d, gamma_d_dot = reference_kernel(consts, state, rho, v, gamma)
    # x1r = [0, gamma_d], x1r_dot = [0, gamma_d_dot ('fixed') or 0]; f = f(x, rho, c)
    fx0 = a1 * beta + a2 * gamma
    fx1 = a3 * beta + a4 * gamma
    fx2 = gamma - cvx * rho
    fx3 = cvx * (psi + beta)
    s0 = beta                                          # eq 18, x2r = 0: s = (x1 - x1r)
    s1 = (gamma - gamma_d) + (k21 * psi + k22 * e)     # + k*x2, k = [0 0; k21 k22]
    u2_0, u2_1, tau0, tau1, xi0, xi1, in_layer = switching_kernel(consts, s0, s1, g0, g1)
    # eqs 19, 20: w = -f1 - k*f2 + x1r_dot + u2
    w0 = -fx0 + u2_0
    w1 = ((-fx1 - (k21 * fx2 + k22 * fx3))
          + (gamma_d_dot if consts[C_FIXED_FEEDFORWARD] != 0.0 else 0.0)) + u2_1
    if rear != 0.0:                                    # known rear input B_rear[:2]*d_r
        w0 = w0 - b4 * rear
        w1 = w1 - b5 * rear
    if consts[C_EXPLICIT] != 0.0:
        w0 = w0 - g0
        w1 = w1 - g1
    u0 = (1.0 / b1) * w0                               # u = B1_inv(c) @ w, first entry
    steer_limit, moment_limit = consts[C_STEER_LIMIT], consts[C_YAW_MOMENT_LIMIT]
    delta = min(max(u0, -steer_limit), steer_limit)
    moment_raw = (w1 - b2 * delta) / b3                # = u[1] if unlimited
    moment = min(max(moment_raw, -moment_limit), moment_limit)
    saturated = delta != u0 or moment != moment_raw
    tau = tau0 if consts[C_VECTOR_NORM] != 0.0 else math.sqrt(tau0 * tau0 + tau1 * tau1)
    state[S_FRONT_STEER], state[S_YAW_MOMENT] = delta, moment
    state[S_SURFACE_1], state[S_SURFACE_2], state[S_TAU] = s0, s1, tau
    state[S_REFERENCE_YAW_RATE], state[S_SATURATED] = gamma_d, saturated
    state[S_TAU_1], state[S_TAU_2], state[S_LAYER_1], state[S_LAYER_2] = tau0, tau1, xi0, xi1
    state[S_IN_LAYER], state[S_REFERENCE_YAW_RATE_DOT] = in_layer, gamma_d_dot
    return (delta, moment, s0, s1, tau, gamma_d, saturated, tau0, tau1, xi0, xi1, in_layer,
            gamma_d_dot, False)
