"""
Compiled period kernels of the observer and the fault estimator (ftc_observer.smo_kernel,
ftc_observer.fault_estimator_kernel), no ROS: the fast path tested equal to the readable form.

* SlidingModeObserver (smo_step) against the matrix form of eqs 12-15
  (ftc_observer.smo_reference, docs/equations.md 1.5) on every option, with speeds sweeping
  the H bins and dropping below v_min;
* TimeDelayEstimator (tde_step) against eq 16 written with the design_model matrices
  (docs/equations.md 1.6), both forms, with and without the low pass and the rear angle;
* both kernels called from another njit function (the future fused period loop) give the
  classes' results bit for bit.
"""
from __future__ import annotations

import math
from typing import Optional

from numba import njit
import numpy as np
import pytest

from ftc_common.design_model import B, B_rear, coefficients, DesignParams, f
from ftc_common.filters import lag_gain, lag_step
from ftc_observer import fault_estimator_kernel, smo_kernel
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.smo import SlidingModeObserver, SmoParams
from ftc_observer.smo_reference import MatrixFormObserver

P = DesignParams()
PERIOD = 0.01  # [s]
N = 200


def _inputs(seed: int, rear: bool) -> tuple[np.ndarray, ...]:
    """y, vx, rho, u, d_r over N samples; vx goes 0 -> 30 m/s and back (every H bin, and
    below v_min = 1 m/s at both ends)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * PERIOD
    y = np.stack([0.2 * np.sin(3 * t), 0.05 * np.cos(5 * t), 0.5 * np.sin(2 * t)], 1) \
        + rng.normal(size=(N, 3)) * 1e-3
    vx = 15.0 - 15.0 * np.cos(2 * np.pi * t / (N * PERIOD))
    rho = 0.01 * np.sin(4 * t)
    u = np.stack([0.03 * np.sin(6 * t), 500.0 * np.cos(6 * t)], 1)
    d_r = 0.01 * np.sin(7 * t) if rear else np.zeros(N)
    return y, vx, rho, u, d_r


# Every option value and every pair of two options' values, in the four combinations that
# test_smo.py's matrix-form test does not run (that test stays at 10-20 m/s).
@pytest.mark.parametrize('switching, injection, mu_law, hold', [
    ('componentwise', 'steering_matched', 'plestan', 'zoh'),
    ('componentwise', 'output', 'product_crossing', 'foh'),
    ('vector_norm', 'steering_matched', 'product_crossing', 'zoh'),
    ('vector_norm', 'output', 'plestan', 'foh')])
@pytest.mark.parametrize('rear', [False, True])
def test_smo_kernel_is_the_matrix_form(switching, injection, mu_law, hold, rear):
    params = SmoParams(switching=switching, injection_map=injection, mu_law=mu_law,
                       measurement_hold=hold)
    obs = SlidingModeObserver(P, params, PERIOD)
    ref = MatrixFormObserver(obs)
    y, vx, rho, u, d_r = _inputs(3, rear)
    for k in range(N):
        out = obs.step(y[k], vx[k], rho[k], u[k], rear_steer=d_r[k])
        x, mu, inj = ref.step(y[k], vx[k], rho[k], u[k], d_r[k])
        # The same operations except the summation order (BLAS) of H*e_y and B*u, and the
        # 'zoh' measurement y_p + 1*(y - y_p) of the reference (= y up to one rounding): a few
        # ulp per substep, far below 1e-12 relative over these 200 periods.
        np.testing.assert_allclose(out.x_hat, x, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.switching_gain, mu, rtol=1e-12)
        np.testing.assert_allclose(out.injection, inj, rtol=1e-10, atol=1e-13)
        assert not out.x_hat.flags.writeable


class _ReadableTde:
    """Eq 16 (docs/equations.md 1.6) with the design_model functions f, B, B_rear and the
    filters' lag_step: the form the estimator's kernel is checked against."""

    def __init__(self, params: TdeParams) -> None:
        self.p = params
        self.alpha = lag_gain(PERIOD, params.lowpass_tau)
        self.hist: list[tuple[np.ndarray, float, float, float]] = []  # (x, vx, rho, d_r)
        self.g: Optional[np.ndarray] = None

    def step(self, x, vx, rho, u, inj, rear) -> np.ndarray:
        raw = None
        if self.p.form == 'injection':
            raw = np.asarray(inj, float)
        elif len(self.hist) == 2:
            (x2, _, _, rear2), (x1, vx1, rho1, rear1) = self.hist
            c = coefficients(P, vx1, self.p.v_min)
            raw = (x1 - x2) / PERIOD - f(x1, rho1, c) - B(c) @ u \
                - B_rear(c) * (0.5 * (rear2 + rear1))
        self.hist = (self.hist + [(np.asarray(x, float), vx, rho, rear)])[-2:]
        if raw is not None:
            self.g = raw if self.g is None else lag_step(self.g, raw, self.alpha)
        return np.zeros(4) if self.g is None else self.g


@pytest.mark.parametrize('form', ['paper', 'injection'])
@pytest.mark.parametrize('tau', [0.02, 0.0])
@pytest.mark.parametrize('rear', [False, True])
def test_tde_kernel_is_eq16(form, tau, rear):
    params = TdeParams(form=form, lowpass_tau=tau)
    tde, ref = TimeDelayEstimator(P, params, PERIOD), _ReadableTde(params)
    rng = np.random.default_rng(5)
    _, vx, rho, u, d_r = _inputs(4, rear)
    x = np.cumsum(rng.normal(size=(N, 4)) * [2e-4, 3e-3, 1e-3, 1e-2], axis=0)
    inj = rng.normal(size=(N, 4)) * [0.1, 2.0, 0.1, 0.5]
    g = np.zeros(4)
    for k in range(N):
        if k % 50 == 17:  # a non-finite sample is skipped: the estimate holds, nothing stored
            bad_x = tde.step(x[k] * math.nan, vx[k], rho[k], u[k], inj[k], rear_steer=d_r[k])
            bad_inj = tde.step(x[k], vx[k], rho[k], u[k], inj[k] * math.nan,
                               rear_steer=d_r[k])  # 'paper' does not read the injection
            np.testing.assert_array_equal(bad_x, g)
            if form == 'injection':
                np.testing.assert_array_equal(bad_inj, g)
            else:
                ref.step(x[k], vx[k], rho[k], u[k], inj[k], d_r[k])
        g = tde.step(x[k], vx[k], rho[k], u[k], inj[k], rear_steer=d_r[k])
        g_ref = ref.step(x[k], vx[k], rho[k], u[k], inj[k], d_r[k])
        # The same operations except B*u (numpy's matmul may round b2*u0 + b3*u1 otherwise,
        # e.g. with an FMA): one rounding of terms of at most ~1e3 here, far below 1e-12. (The
        # reference always subtracts B_rear*mean(d_r); with d_r = 0 that is an exact - 0.0.)
        np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-12)
        assert tde.ready == (ref.g is not None)
    assert tde.invalid_inputs == (N // 50) * (2 if form == 'injection' else 1)


@njit
def _fused(smo_state, smo_k, h, tde_state, tde_k, y, vx, rho, u, d_r, out):
    """Both kernels in one compiled loop, as a fused period loop would call them."""
    for i in range(y.shape[0]):
        inj = smo_kernel.smo_step(smo_state, smo_k, h, y[i, 0], y[i, 1], y[i, 2], vx[i],
                                  rho[i], u[i, 0], u[i, 1], d_r[i])
        fault_estimator_kernel.tde_step(
            tde_state, tde_k, smo_state[0], smo_state[1], smo_state[2], smo_state[3], vx[i],
            rho[i], u[i, 0], u[i, 1], d_r[i], inj[0], inj[1], inj[2], inj[3])
        for j in range(4):
            out[i, j] = smo_state[smo_kernel.S_X + j]
            out[i, 4 + j] = tde_state[fault_estimator_kernel.S_G + j]


def test_kernels_are_callable_from_compiled_code():
    obs = SlidingModeObserver(P, SmoParams(), PERIOD)
    tde = TimeDelayEstimator(P, TdeParams(form='injection'), PERIOD)
    y, _, rho, u, d_r = _inputs(6, True)
    vx = np.full(N, 12.1)  # one speed bin: the fused loop is given one H
    expected = np.empty((N, 8))
    for k in range(N):
        out = obs.step(y[k], vx[k], rho[k], u[k], rear_steer=d_r[k])
        g = tde.step(out.x_hat, vx[k], rho[k], u[k], out.injection, rear_steer=d_r[k])
        expected[k] = np.r_[out.x_hat, g]
    obs.reset()
    tde.reset()
    got = np.empty((N, 8))
    _fused(obs._state, obs._consts, obs._gain(12.1), tde._state, tde._consts, y, vx, rho, u,
           d_r, got)
    np.testing.assert_array_equal(got, expected)
