"""The upper-layer SMC in its readable matrix form (seed 000 eqs 18-21, docs/equations.md 1.7):
the reference :class:`ftc_controller.smc.SlidingModeController` is checked against. The
controller's ``step`` writes the same operations out on scalar floats for speed
(ftc_controller/test/test_smc.py checks the two agree to rounding on every option).
"""
from __future__ import annotations

import numpy as np

from ftc_common.design_model import B1, B_rear, DesignParams, coefficients, f
from ftc_controller.smc import SmcOutput, SmcParams, surface_matrix


def matrix_form_control(design: DesignParams, p: SmcParams, out: SmcOutput, x, vx, rho, g_hat,
                        rear: float = 0.0):
    """Eqs 18-21 in matrix form with the design_model functions: (delta_f, DeltaMz, s, tau per
    channel, layer per channel) for the state x = [beta, gamma, psi, e], speed vx, curvature
    rho, fault estimate g_hat and rear angle; gamma_d and its derivative are taken from
    ``out`` (the controller's output of the same period, whose reference filter this does
    not repeat)."""
    v = max(vx, p.v_min)
    c = coefficients(design, v, p.v_min)
    k = surface_matrix(p, v)
    x1r = np.array([0.0, out.reference_yaw_rate])
    x1r_dot = np.array([0.0, out.reference_yaw_rate_dot if p.feedforward == 'fixed' else 0.0])
    fx, g1 = f(x, rho, c), g_hat[:2]
    s = (x[:2] - x1r) + k @ x[2:]
    if p.switching == 'vector_norm':
        tau = p.epsilon + p.tde_error_bound if p.explicit_compensation \
            else float(np.linalg.norm(g1)) + p.epsilon
        taus, xis = np.array([tau, tau]), np.full(2, max(p.xi2, tau / p.layer_gain_max))
        u2 = -tau * s / max(float(np.linalg.norm(s)), xis[0])
    else:
        eps = np.asarray(p.epsilon_componentwise)
        taus = eps + p.tde_error_bound if p.explicit_compensation else np.abs(g1) + eps
        xis = np.maximum(np.asarray(p.xi2_componentwise), taus / p.layer_gain_max)
        u2 = -taus * np.clip(s / xis, -1.0, 1.0)
    w = -fx[:2] - k @ fx[2:] + x1r_dot + u2 - B_rear(c)[:2] * rear
    if p.explicit_compensation:
        w = w - g1
    u = np.linalg.solve(B1(c), w)
    delta = min(max(float(u[0]), -p.steer_limit), p.steer_limit)
    moment = min(max((float(w[1]) - c.b2 * delta) / c.b3, -p.yaw_moment_limit),
                 p.yaw_moment_limit)
    return delta, moment, s, taus, xis
