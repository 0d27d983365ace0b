"""The sliding-mode observer in its readable matrix form (seed 000 eqs 12-15,
docs/equations.md 1.5): the reference :class:`ftc_observer.smo.SlidingModeObserver` is
checked against. The observer's ``step`` writes the same operations out on scalar floats for
speed (ftc_observer/test/test_smo.py checks the two agree to rounding on every option).
"""
from __future__ import annotations

import numpy as np

from ftc_common.design_model import B, B_rear, coefficients, f
from ftc_observer.smo import SlidingModeObserver, injection_map


class MatrixFormObserver:
    """
    Eqs 12-15 in matrix form with the design_model functions (f, B, B_rear, injection_map, H),
    substepped as in the module docstring: the reference the observer's float loop is checked
    against (the observer writes the same operations out on floats, for speed).
    """

    def __init__(self, obs: SlidingModeObserver) -> None:
        self.obs, self.p = obs, obs.params
        self.mu = np.clip(np.asarray(self.p.mu0, float), obs._mu_min, obs.mu_max)
        self.x = None

    def step(self, y, vx, rho, u, rear=0.0):
        obs, p = self.obs, self.p
        y, u = np.asarray(y, float), np.asarray(u, float)
        if self.x is None:
            self.x, self.e_prev = np.r_[0.0, y], np.r_[0.0, y][1:] - y
            self.prev = (y, rho, rear)
            return self.x, self.mu, np.zeros(4)
        c = coefficients(obs.design, vx, p.v_min)
        h, gam, bu = obs.gain(vx), injection_map(c, p.injection_map), B(c) @ u
        y_p, rho_p, rear_p = self.prev
        x, inj_sum, n = self.x, np.zeros(4), obs.substeps
        for j in range(n):
            w = (j + 0.5) / n if p.measurement_hold == 'foh' else 1.0
            y_j, rho_j = y_p + w * (y - y_p), rho_p + w * (rho - rho_p)
            e_y = x[1:] - y_j
            if p.switching == 'componentwise':
                lam = -self.mu * np.clip(e_y / np.asarray(p.xi1), -1.0, 1.0)
            else:
                lam = -self.mu * e_y / max(float(np.linalg.norm(e_y)), p.xi1_norm)
            inj = -(h @ e_y) + gam @ lam
            known = bu + B_rear(c) * (rear_p + w * (rear - rear_p))
            x = x + obs.dt_sub * (f(x, rho_j, c) + known + inj)
            inj_sum += inj
            mag, xi0 = np.abs(e_y), np.asarray(p.xi0)
            sign = np.sign(mag - xi0) if p.mu_law == 'plestan' \
                else np.sign((mag - xi0) * (np.abs(self.e_prev) - xi0))
            self.mu = np.clip(self.mu + obs._k * mag * sign, obs._mu_min, obs.mu_max)
            self.e_prev = e_y
        self.x, self.prev = x, (y, rho, rear)
        return x, self.mu, inj_sum / n
