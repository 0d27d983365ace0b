"""
The compiled SMC step (ftc_controller.smc_kernel) against the readable forms, no ROS.

The fast path is :meth:`SlidingModeController.step` (a thin wrapper of
:func:`smc_step_kernel`); the readable forms are the reference filter of docs/equations.md 1.7
written out below and the matrix form of eqs 18-21 (:mod:`ftc_controller.smc_reference`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import replace
import math

from ftc_common.design_model import DesignParams
from ftc_common.filters import lag_gain
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.smc import SlidingModeController, SmcOutput, SmcParams, yaw_rate_limit
from ftc_controller.smc_kernel import N_STATE, S_RHO_F, S_STARTED, smc_step_kernel
from ftc_controller.smc_reference import matrix_form_control
import numpy as np
import pytest

DESIGN = DesignParams.from_vehicle(load_vehicle_params('chen2019'))
DT = 0.01

VARIANTS = [SmcParams(switching=switching, feedforward=feedforward, explicit_compensation=explicit,
                      tde_error_bound=0.1 if explicit else 0.0)
            for switching in ('vector_norm', 'componentwise')
            for feedforward in ('fixed', 'literal') for explicit in (False, True)]


def reference_readable(params: SmcParams, period: float, rhos, speeds, gammas
                       ) -> list[tuple[float, float]]:
    """(gamma_d, gamma_d_dot) of 1.7 [proposed] along a sequence: gamma_d = v*rho clamped to
    the friction limit, rho_f a first-order lag of rho started at the driven curvature gamma/v,
    gamma_d_dot = v*(rho_f increment)/dt while |v*rho_f| is below the limit."""
    a = lag_gain(period, params.rho_filter_tau)
    rho_f, out = None, []
    for rho, vx, gamma in zip(rhos, speeds, gammas):
        v = max(vx, params.v_min)
        limit = yaw_rate_limit(params, v)
        if rho_f is None:
            rho_f, rho_f_dot = float(np.clip(gamma, -limit, limit)) / v, 0.0
        else:
            step = a * (rho - rho_f)
            rho_f, rho_f_dot = rho_f + step, step / period
        gamma_d = float(np.clip(v * rho, -limit, limit))
        out.append((gamma_d, v * rho_f_dot if abs(v * rho_f) < limit else 0.0))
    return out


def drive(ctl: SlidingModeController, rng: np.random.Generator, steps: int):
    """Random inputs with curvature steps and a speed ramp through v_min; yields each
    period's inputs and output."""
    for k in range(steps):
        x = rng.normal(size=4) * [0.02, 0.2, 0.05, 0.5] * (4.0 if k % 9 == 0 else 1.0)
        g_hat = rng.normal(size=4) * (0.5 if k % 3 else 3.0)
        vx = -1.0 + 30.0 * k / steps
        rho = (0.01 if (k // 40) % 2 else -0.03) + 0.002 * rng.normal()
        rear = 0.01 * rng.normal() if k % 2 else 0.0
        yield x, vx, rho, g_hat, rear, ctl.step(x, vx, rho, g_hat, rear_steer=rear)


@pytest.mark.parametrize('params', VARIANTS + [
    replace(VARIANTS[0], mu_road=0.1, layer_gain_max=2.0),
    replace(VARIANTS[4], steer_limit=0.02, yaw_moment_limit=50.0)])
def test_step_equals_the_readable_forms(params: SmcParams) -> None:
    # reference filter: the same IEEE operations in the same order (no fastmath; the filter
    # gain and k21 = 2*zeta*wn, wn^2 packed from Python), so equal to the last bit. Commands:
    # the matrix form solves B1 u = w with numpy (LU, other rounding), so 1e-10 relative
    # (+1e-9 absolute on moments of ~1e3 N m); s, tau and the layer: a few roundings, 1e-12.
    ctl = SlidingModeController(DESIGN, params, DT)
    rows = list(drive(ctl, np.random.default_rng(5), 400))
    expected = reference_readable(params, DT, [r[2] for r in rows], [r[1] for r in rows],
                                  [r[0][1] for r in rows])
    for (x, vx, rho, g_hat, rear, out), (gamma_d, gamma_d_dot) in zip(rows, expected):
        assert (out.reference_yaw_rate, out.reference_yaw_rate_dot) == (gamma_d, gamma_d_dot)
        delta, moment, s, taus, xis = matrix_form_control(DESIGN, params, out, x, vx, rho,
                                                          g_hat, rear)
        np.testing.assert_allclose([out.front_steer, out.yaw_moment], [delta, moment],
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.surface, s, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.tau_components, taus, rtol=1e-12)
        np.testing.assert_allclose(out.layer, xis, rtol=1e-12)
        tau = taus[0] if params.switching == 'vector_norm' else float(np.linalg.norm(taus))
        assert out.tau == pytest.approx(tau, rel=1e-12)
        assert out.in_layer == (bool(np.linalg.norm(s) <= xis[0])
                                if params.switching == 'vector_norm'
                                else bool(np.all(np.abs(s) <= xis)))


def test_output_is_a_plain_smc_output_with_read_only_views() -> None:
    ctl = SlidingModeController(DESIGN, SmcParams(), DT)
    out = ctl.step(np.array([0.01, 0.05, 0.02, 0.3]), 20.0, 0.004, np.array([0.1, 0.2, 0, 0]))
    assert set(vars(out)) == {f.name for f in dataclasses.fields(SmcOutput)}
    rebuilt = SmcOutput(**vars(out))          # what the dataclass __init__ makes of it
    assert vars(rebuilt).keys() == vars(out).keys() and repr(rebuilt) == repr(out)
    for name in ('surface', 'tau_components', 'layer'):
        view = getattr(out, name)
        assert view.shape == (2,) and view.dtype == np.float64 and not view.flags.writeable
        assert view.base is out.surface.base
    assert isinstance(out.saturated, bool) and isinstance(out.in_layer, bool)
    assert isinstance(out.front_steer, float) and isinstance(out.tau, float)


def test_held_output_is_the_last_one_and_the_state_is_untouched() -> None:
    ctl = SlidingModeController(DESIGN, SmcParams(), DT)
    first = ctl.step(np.array([0.0, 0.1, 0.0, 0.2]), 20.0, 0.01, np.zeros(4))
    state = ctl._state.copy()
    held = ctl.step(np.array([0.0, math.nan, 0.0, 0.2]), 20.0, 0.01, np.zeros(4))
    assert held.held and ctl.invalid_inputs == 1
    for f in dataclasses.fields(SmcOutput):   # the same values, the same read-only views
        if f.name != 'held':
            assert getattr(held, f.name) is getattr(first, f.name), f.name
    np.testing.assert_array_equal(ctl._state, state)
    # what a compiled caller sees: the kernel repeats the last output from its state
    raw = smc_step_kernel(ctl._consts, ctl._state, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 20.0,
                          0.0, 0.0)
    assert raw[-1] and raw[:2] == (first.front_steer, first.yaw_moment)
    assert raw[2:4] == tuple(first.surface) and raw[12] == first.reference_yaw_rate_dot
    ctl.reset()
    assert ctl._state.shape == (N_STATE,) and ctl._state[S_STARTED] == 0.0
    zero = ctl.step(np.zeros(4), 20.0, 0.0, np.array([math.nan, 0.0, 0.0, 0.0]))
    assert zero.held and (zero.front_steer, zero.yaw_moment, zero.in_layer) == (0.0, 0.0, True)


def test_set_params_keeps_the_filter_and_uses_the_new_constants() -> None:
    params = SmcParams()
    ctl = SlidingModeController(DESIGN, params, DT)
    x, g_hat = np.array([0.01, 0.05, 0.02, 0.3]), np.array([0.3, -0.4, 0.0, 0.0])
    for _ in range(5):
        ctl.step(x, 20.0, 0.01, g_hat)
    rho_f = float(ctl._state[S_RHO_F])
    other = replace(params, switching='componentwise', wn=2.0, feedforward='literal')
    ctl.set_params(other)
    assert ctl._state[S_RHO_F] == rho_f
    out = ctl.step(x, 20.0, 0.01, g_hat)
    delta, moment, s, taus, xis = matrix_form_control(DESIGN, other, out, x, 20.0, 0.01, g_hat)
    np.testing.assert_allclose([out.front_steer, out.yaw_moment], [delta, moment],
                               rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(out.layer, xis, rtol=1e-12)
