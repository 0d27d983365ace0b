"""
Tests of the orientated tyre-force allocation (ftc_allocator.allocation), no ROS.

Reference data: docs/equations.md 1.8 (unit-test data of eqs 27, 29, 31), section 0 (signs, wheel
numbering 1 FR, 2 FL, 3 RL, 4 RR). Arrays of the module are in WHEELS order (FL, FR, RL, RR);
the seed 000 data are compared through SEED000_NUMBER, never a hard-coded order.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import subprocess
import sys

from ftc_allocator.allocation import (
    adaptive_kf, allocate_augmented, allocate_closed_form, allocate_with_limits,
    AllocatorParams, bx_row, force_row, load_proportional_split, speed_force_demand,
    TorqueAllocator, vertical_loads, weights)
from ftc_common.vehicle import G_ACC, load_vehicle_params, wheel_positions
from ftc_common.wheels import FL, FR, INDEX, RL, RR, SEED000_NUMBER, WHEELS
import numpy as np
import pytest

VEH = load_vehicle_params('chen2019')
MG = VEH.m * G_ACC
#: WHEELS indices in seed 000 number order 1..4 (FR, FL, RL, RR), from the mapping table.
SEED_ORDER = [INDEX[name] for name in sorted(WHEELS, key=SEED000_NUMBER.__getitem__)]


def seed(values: np.ndarray) -> np.ndarray:
    """Re-order a WHEELS-ordered array into seed 000 numbering (1 FR, 2 FL, 3 RL, 4 RR)."""
    return np.asarray(values)[SEED_ORDER]


def cost_23(fx: np.ndarray, bx: np.ndarray, w: np.ndarray, kf: float, dmz: float) -> float:
    """J of eq 23, written out independently of the module."""
    return kf * float(fx @ (w * fx)) + (1.0 - kf) * (float(bx @ fx) - dmz) ** 2


# --- optimality conditions of the quadratic costs (no iterative optimiser) -----------------
#
# J(f) = kf*f'Wf + (1-kf)*(Af - v)'Q(Af - v) (eq 23: A = Bx, Q = 1; the augmented cost:
# A = [force row; Bx]) is a quadratic with Hessian 2*M, M = kf*W + (1-kf)*A'QA, and
# lambda_min(M) >= kf*min(w) > 0 (Weyl: A'QA is positive semi-definite; eq 26). So f* is THE
# minimiser iff grad J(f*) = 2*kf*W f* + 2*(1-kf)*A'Q(Af* - v) = 0, and exactly
# J(f* + d) - J(f*) = grad'd + d'Md. The tests check these conditions on the computed f*
# to a rounding budget derived from the problem's own numbers, not against an optimiser's
# stopping point (a BFGS comparison at 1e-2 N failed on another CPU by 0.0114 N).
#
# Rounding budget (Higham, Accuracy and Stability of Numerical Algorithms, 2002, sec. 3.1:
# a sum/dot product of n terms has forward error <= gamma_n*sum|terms|, gamma_n ~ n*eps):
# (27) costs ~12 roundings per component (q = sum Bx^2/w, no cancellation in kf + (1-kf)*q),
# so |f - f*| <= 12*eps*|f*| and the exact gradient there, 2*M*(f - f*), is <= 12*eps*scale;
# evaluating the gradient adds <= ~8*eps*scale, scale = the sum of |terms| of its formula.
# Likewise J itself is evaluated to <= ~10*eps*(sum of |terms|). ROUNDING_ULPS = 100 is 5x
# the worst case (200x the measured 0.4 eps), whatever the summation order, BLAS or FMA use;
# an allocation wrong by more than ~1e-13 of the force scale (1e-10 N per kN) fails it.
EPS = float(np.finfo(np.float64).eps)
ROUNDING_ULPS = 100.0
#: J-increase asked of a minimum along each probe direction, in units of J's rounding floor.
PROBE_MARGIN = 1e6


def _problem(rows, w, v, q):
    a = np.atleast_2d(np.asarray(rows, dtype=float))
    return a, np.asarray(w, dtype=float), np.atleast_1d(np.asarray(v, dtype=float)), \
        np.atleast_1d(np.asarray(q, dtype=float))


def quadratic_cost(f, rows, w, kf, v, q) -> float:
    """J = kf*f'Wf + (1-kf)*(Af - v)'Q(Af - v); one row Bx with Q = 1 is eq 23 (cost_23)."""
    a, w, v, q = _problem(rows, w, v, q)
    r = a @ f - v
    return kf * float(f @ (w * f)) + (1.0 - kf) * float(r @ (q * r))


def cost_gradient(f, rows, w, kf, v, q) -> np.ndarray:
    """Analytic gradient of :func:`quadratic_cost`: 2*kf*W f + 2*(1-kf)*A'Q(Af - v)."""
    a, w, v, q = _problem(rows, w, v, q)
    return 2.0 * kf * w * f + 2.0 * (1.0 - kf) * (a.T @ (q * (a @ f - v)))


def gradient_scale(f, rows, w, kf, v, q) -> np.ndarray:
    """Per component, the sum of |terms| of the gradient formula (its rounding is relative
    to this, not to the gradient, which is 0 at the optimum)."""
    a, w, v, q = _problem(rows, w, v, q)
    return 2.0 * kf * w * np.abs(f) \
        + 2.0 * (1.0 - kf) * (np.abs(a).T @ (q * (np.abs(a) @ np.abs(f) + np.abs(v))))


def cost_rounding(f, rows, w, kf, v, q, ulps: float = ROUNDING_ULPS) -> float:
    """Bound on the rounding error of a computed J near f: ulps*eps*(sum of |terms|)."""
    a, w, v, q = _problem(rows, w, v, q)
    terms = kf * float(w @ (f * f)) \
        + (1.0 - kf) * float(q @ (np.abs(a) @ np.abs(f) + np.abs(v)) ** 2)
    return ulps * EPS * terms


def assert_minimiser(f, rows, w, kf, v, q, ulps: float = ROUNDING_ULPS) -> None:
    """f is the unconstrained minimiser of quadratic_cost: zero gradient, positive-definite
    Hessian, and a larger J at f +- h*u for 32 random unit directions u (fixed seed)."""
    a, w, v, q = _problem(rows, w, v, q)
    f = np.asarray(f, dtype=float)
    # first-order condition
    g = cost_gradient(f, a, w, kf, v, q)
    tol = ulps * EPS * gradient_scale(f, a, w, kf, v, q)
    assert np.all(np.abs(g) <= tol), (g, tol)
    # second-order condition: 2*M >= 2*kf*min(w) (Weyl), eigvalsh's error <= ~n*eps*||H||
    hessian = 2.0 * (kf * np.diag(w) + (1.0 - kf) * a.T @ (q[:, None] * a))
    lam_min = kf * float(np.min(w))
    assert np.linalg.eigvalsh(hessian).min() >= 2.0 * lam_min \
        - ulps * EPS * np.linalg.norm(hessian, 2) > 0.0
    # cost values: h such that the guaranteed increase lam_min*h^2 is PROBE_MARGIN times J's
    # rounding floor (h ~ 1e-3 of the force scale here); J(f*+hu) - J(f*-hu) = 2h*grad'u = 0
    # up to that floor (a quadratic: no truncation error)
    err = cost_rounding(f, a, w, kf, v, q, ulps)
    h = math.sqrt(PROBE_MARGIN * err / lam_min)
    j0 = quadratic_cost(f, a, w, kf, v, q)
    for u in np.random.default_rng(23).normal(size=(32, f.size)):
        d = h * u / np.linalg.norm(u)
        j_plus = quadratic_cost(f + d, a, w, kf, v, q)
        j_minus = quadratic_cost(f - d, a, w, kf, v, q)
        assert min(j_plus, j_minus) - j0 >= 0.5 * lam_min * h * h, (j0, j_plus, j_minus)
        assert abs(j_plus - j_minus) <= 4.0 * err, (j_plus - j_minus, err)


def allocator(**changes) -> TorqueAllocator:
    return TorqueAllocator(VEH, dataclasses.replace(AllocatorParams(), **changes))


#: J (23) as printed: the demand term unscaled (q_M = 1); the docs/equations.md numeric data of
#: eq 27 assume it. The default is AllocatorParams.moment_row_weight = 100 1/m^2.
PRINTED = {'moment_row_weight': 1.0}


# --- eqs 29, 31: loads and weights -------------------------------------------------------

def test_seed_order_mapping_is_the_documented_one():
    # Guards the helper every seed-000 comparison below relies on.
    assert [WHEELS[i] for i in SEED_ORDER] == [
        'front_right', 'front_left', 'rear_left', 'rear_right']


def test_static_loads_and_weights_match_equations_data():
    fz = vertical_loads(VEH, 0.0, 0.0)
    # docs/equations.md 1.8 prints 1 decimal (loads) and 4 decimals (weights): half an ulp of that.
    np.testing.assert_allclose(seed(fz), [2161.5, 2161.5, 1762.5, 1762.5], atol=0.05)
    np.testing.assert_allclose(seed(weights(fz, VEH.m)), [0.9077, 0.9077, 1.1132, 1.1132],
                               atol=5e-5)
    np.testing.assert_allclose(fz, VEH.static_wheel_loads, rtol=1e-12)


@pytest.mark.parametrize('ax, ay', [(0.0, 0.0), (2.0, 0.0), (-3.0, 4.0), (1.0, -4.9),
                                    (-9.0, 9.0), (12.0, -15.0)])
def test_sum_of_loads_is_mg_and_clamp_holds(ax, ay):
    # The last two cases drive some wheels into the clamp; the transfer clamp keeps the sum.
    fz = vertical_loads(VEH, ax, ay, fz_min_fraction=0.05)
    assert fz.sum() == pytest.approx(MG, rel=1e-12)
    assert fz.min() >= 0.05 * MG / 4.0 * (1.0 - 1e-12)


def test_load_transfer_signs_eq29():
    fz = vertical_loads(VEH, 0.0, 3.0)    # ay > 0: left turn, the right wheels are loaded
    assert fz[FR] > fz[FL] and fz[RR] > fz[RL]
    fz = vertical_loads(VEH, 2.0, 0.0)    # ax > 0: the rear is loaded
    static = vertical_loads(VEH, 0.0, 0.0)
    assert fz[RL] > static[RL] and fz[RR] > static[RR] and fz[FL] < static[FL]
    # Magnitudes from eq 29 written out in seed numbering (FR = 1: lr*(... + m*ay*h/(2*bf*l))).
    ax, ay, wheelbase = 1.5, -2.5, VEH.l
    m, h, lf, lr, bf, br = VEH.m, VEH.h, VEH.lf, VEH.lr, VEH.bf, VEH.br
    expected = [lr * (MG / (2 * wheelbase) + m * ay * h / (2 * bf * wheelbase)) - m * ax * h / (2 * wheelbase),
                lr * (MG / (2 * wheelbase) - m * ay * h / (2 * bf * wheelbase)) - m * ax * h / (2 * wheelbase),
                lf * (MG / (2 * wheelbase) - m * ay * h / (2 * br * wheelbase)) + m * ax * h / (2 * wheelbase),
                lf * (MG / (2 * wheelbase) + m * ay * h / (2 * br * wheelbase)) + m * ax * h / (2 * wheelbase)]
    np.testing.assert_allclose(seed(vertical_loads(VEH, ax, ay)), expected, rtol=1e-12)


def test_load_proportional_behaviour():
    # More force on the more loaded wheel: at delta_f = 0, FL/FR and RL/RR have equal |Bx|,
    # so |Fx_i| is proportional to 1/w_i = 4*Fz_i/(m*g) (eqs 27, 31).
    fz = vertical_loads(VEH, 0.0, 3.0)
    fx = allocate_closed_form(bx_row(VEH, 0.0), weights(fz, VEH.m), 0.3, 1000.0)
    assert abs(fx[FR]) > abs(fx[FL]) and abs(fx[RR]) > abs(fx[RL])
    assert abs(fx[FR]) / abs(fx[FL]) == pytest.approx(fz[FR] / fz[FL], rel=1e-12)
    # eq 30 split sums to the total and follows the loads
    split = load_proportional_split(fz, 500.0)
    assert split.sum() == pytest.approx(500.0, rel=1e-12)
    np.testing.assert_allclose(split / fz, split[0] / fz[0], rtol=1e-12)


# --- rows (3), (3') ----------------------------------------------------------------------

@pytest.mark.parametrize('df, dr', [(0.0, 0.0), (0.2, 0.0), (-0.35, 0.1)])
def test_physical_row_is_the_moment_of_the_wheel_forces(df, dr):
    # Independent route: z-moment x*Fy - y*Fx of a unit force along each wheel's heading at
    # the positions of ftc_common.vehicle.wheel_positions.
    x, y = wheel_positions(VEH)
    delta = np.array([df if name.startswith('front') else dr for name in WHEELS])
    expected = x * np.sin(delta) - y * np.cos(delta)
    np.testing.assert_allclose(bx_row(VEH, df, dr), expected, rtol=1e-12, atol=1e-15)


def test_paper_literal_row_reproduces_eq3():
    df = 0.12
    literal = bx_row(VEH, df, rear_steer=0.3, convention='paper_literal')  # rear ignored
    # eq 3 as printed: sum_i Fx_i*((-1)^i*b_s*cos(df) + lf*sin(df)), i = 1 FR .. 4 RR
    expected = [(-1) ** i * VEH.bf * math.cos(df) + VEH.lf * math.sin(df) for i in (1, 2, 3, 4)]
    np.testing.assert_allclose(seed(literal), expected, rtol=1e-12)
    # ... which differs from the physical row in the FR sign and the diagonal pairing.
    physical = bx_row(VEH, df)
    assert np.sign(literal[FR]) != np.sign(physical[FR])
    assert literal[FR] == pytest.approx(literal[RL])
    result = allocator(bx_convention='paper_literal', kf_mode='fixed', kf_fixed=0.5,
                       speed_keeping='none').step(800.0, df, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0)
    assert result.yaw_moment_achieved == pytest.approx(float(literal @ result.force), rel=1e-12)


def test_positive_moment_pushes_the_right_wheels_forward():
    # docs/equations.md section 0: a forward force on a right-hand wheel gives a CCW (+) moment.
    for df in (0.0, 0.2, -0.2):
        result = allocator(speed_keeping='none').step(1500.0, df, 0.0, 0.0, 20.0, 20.0,
                                                      0.02, 1.0)
        f = result.force
        assert f[FR] > 0.0 and f[RR] > 0.0 and f[FL] < 0.0 and f[RL] < 0.0
        assert f[FR] > f[FL] and f[RR] > f[RL]
        assert result.yaw_moment_achieved > 0.0


# --- eqs 27, 32 --------------------------------------------------------------------------

@pytest.mark.parametrize('kf, expected, achieved', [
    (0.5, [250.9, -250.9, -204.6, 204.6], 706.0),
    (0.1, [339.7, -339.7, -277.0, 277.0], 956.0)])
def test_closed_form_matches_equations_unit_data(kf, expected, achieved):
    fz = vertical_loads(VEH, 0.0, 0.0)
    fx = allocate_closed_form(bx_row(VEH, 0.0), weights(fz, VEH.m), kf, 1000.0)
    # Data printed to 0.1 N and 1 N m: tolerances of half the last printed digit.
    np.testing.assert_allclose(seed(fx), expected, atol=0.05)
    assert float(bx_row(VEH, 0.0) @ fx) == pytest.approx(achieved, abs=0.5)
    # ... and the printed shrink formula DeltaMz*(1-kf)*q/(kf + (1-kf)*q), q = 4*b_s^2
    q = 4.0 * VEH.bf ** 2
    assert float(bx_row(VEH, 0.0) @ fx) == pytest.approx(
        1000.0 * (1 - kf) * q / (kf + (1 - kf) * q), rel=1e-12)


@pytest.mark.parametrize('kf, df, ax, ay, dmz', [
    (0.5, 0.0, 0.0, 0.0, 1000.0), (0.1, 0.15, 1.0, 3.0, -2500.0), (0.9, -0.3, -2.0, -4.0, 400.0)])
def test_closed_form_is_the_minimiser_of_j23(kf, df, ax, ay, dmz):
    w = weights(vertical_loads(VEH, ax, ay), VEH.m)
    bx = bx_row(VEH, df)
    fx = allocate_closed_form(bx, w, kf, dmz)
    # optimality conditions of J (23) at (27): zero gradient, Hessian > 0, J larger around it
    assert_minimiser(fx, bx, w, kf, dmz, 1.0)
    assert quadratic_cost(fx, bx, w, kf, dmz, 1.0) == pytest.approx(
        cost_23(fx, bx, w, kf, dmz), rel=1e-12)        # the helper is eq 23 (cost_23)
    # Direct (27) with the 4x4 matrix: LAPACK's LU solve is backward stable, forward error
    # <~ kappa*n*eps with kappa(M) <= 30 in these cases, i.e. ~1e-14; 1e-10 on any BLAS.
    hessian = kf * np.diag(w) + (1 - kf) * np.outer(bx, bx)
    np.testing.assert_allclose(fx, np.linalg.solve(hessian, (1 - kf) * bx * dmz), rtol=1e-10)
    # achieved moment = the shrink formula DeltaMz*(1-kf)*q/(kf + (1-kf)*q), q = sum Bx^2/w
    # (all Bx_i*Fx_i of one sign: no cancellation, ~10 roundings)
    q = float(np.sum(bx * bx / w))
    assert float(bx @ fx) == pytest.approx(dmz * (1 - kf) * q / (kf + (1 - kf) * q), rel=1e-12)
    assert abs(float(bx @ fx)) < abs(dmz)      # eq 27 under-delivers (docs/equations.md 4.1 item 10)


def test_augmented_is_the_minimiser_of_its_cost():
    kf, df, dr, ax, ay = 0.3, 0.2, -0.05, 1.0, 3.5
    w = weights(vertical_loads(VEH, ax, ay), VEH.m)
    rows = np.vstack((force_row(df, dr), bx_row(VEH, df, dr)))
    v = np.array([600.0, 1800.0])
    q = np.array([VEH.bf ** 2, 1.0])
    fx = allocate_augmented(rows, w, kf, v, q)
    # Optimality conditions as for (27). The k x k solve of the push-through form is backward
    # stable (LU with pivoting), so it adds <= kappa(gram)*gamma_k*eps of the scale: budget
    # scaled by kappa (2.1 here).
    gram = (rows / w) @ rows.T + np.diag(kf / (1 - kf) / q)
    assert_minimiser(fx, rows, w, kf, v, q, ulps=ROUNDING_ULPS * np.linalg.cond(gram))
    # one row with Q = 1 is exactly (27)
    np.testing.assert_allclose(allocate_augmented(rows[1], w, kf, [1800.0], [1.0]),
                               allocate_closed_form(rows[1], w, kf, 1800.0), rtol=1e-12)


def test_augmented_meets_the_force_and_the_moment():
    # delta = 0, ay = 0: the rows are W^-1-orthogonal, so with (23) as printed (q_M = 1) the
    # moment row is exactly (27) (706 N m of 1000 at kf = 0.5) and the force row delivers
    # s_F = 4/(kf/(1-kf)/(100*b_s^2) + 4) = 0.9958 of its demand (force_row_weight 100).
    result = allocator(kf_mode='fixed', kf_fixed=0.5, k_i=0.0, **PRINTED).step(
        1000.0, 0.0, 0.0, 0.0, 19.5, 20.0, 0.0, 0.0)
    demand = VEH.m * 1.0 * 0.5 + 0.015 * MG
    assert result.total_force_demand == pytest.approx(demand, rel=1e-12)
    s_f = 4.0 / (1.0 / (100.0 * VEH.bf ** 2) + 4.0)
    assert result.total_force_achieved == pytest.approx(s_f * demand, rel=1e-9)
    assert result.total_force_achieved == pytest.approx(demand, rel=5e-3)
    assert result.yaw_moment_achieved == pytest.approx(706.1, abs=0.05)
    # Small kf: both rows are met to within 1 % while steering and cornering (coupled rows).
    result = allocator(kf_mode='fixed', kf_fixed=0.01, k_i=0.0).step(
        1000.0, 0.1, 0.5, 3.0, 19.5, 20.0, 0.0, 0.0)
    assert result.total_force_achieved == pytest.approx(result.total_force_demand, rel=1e-2)
    assert result.yaw_moment_achieved == pytest.approx(1000.0, rel=1e-2)
    # The docs/equations.md weight (1) shrinks the force row like the moment row (same q = 4 b_s^2).
    result = allocator(kf_mode='fixed', kf_fixed=0.5, k_i=0.0, force_row_weight=1.0,
                       **PRINTED).step(1000.0, 0.0, 0.0, 0.0, 19.5, 20.0, 0.0, 0.0)
    assert result.total_force_achieved / demand == pytest.approx(0.7061, abs=1e-4)
    # Default q_M = 100 1/m^2 scales both rows: q = 4*b_s^2 = 2.4025 m^2 gives the moment
    # fraction q/(kf/(1-kf)/q_M + q) = 0.99585 and the force fraction
    # 4/(kf/(1-kf)/(q_M*100*b_s^2) + 4) = 0.99996 at kf = 0.5.
    result = allocator(kf_mode='fixed', kf_fixed=0.5, k_i=0.0).step(
        1000.0, 0.0, 0.0, 0.0, 19.5, 20.0, 0.0, 0.0)
    q = 4.0 * VEH.bf ** 2
    assert result.yaw_moment_achieved == pytest.approx(1000.0 * q / (0.01 + q), rel=1e-9)
    assert result.total_force_achieved == pytest.approx(
        demand * 4.0 / (1.0 / (1e4 * VEH.bf ** 2) + 4.0), rel=1e-9)


@pytest.mark.parametrize('speed_keeping', ['augmented', 'none', 'load_proportional'])
@pytest.mark.parametrize('df, ay', [(0.0, 0.0), (0.1, 3.0), (-0.08, -4.0)])
def test_default_delivers_the_moment_at_the_nominal_kf(speed_keeping, df, ay):
    # moment_row_weight [proposed]: at the kf = 0.95 clamp where the adaptive law (32') sits in
    # fault-free driving (|beta_hat|*||g1_hat|| small) the default must deliver >= 90 % of
    # DeltaMz (measured 92.7 % at delta = 0: q/(19/100 + q), q = 4*b_s^2), where (23) as
    # printed delivers ~11 % (q/(19 + q)).
    kw = dict(speed_keeping=speed_keeping, k_i=0.0)
    nominal = allocator(**kw).step(2000.0, df, 0.0, ay, 20.0, 20.0, 0.0, 0.0)
    assert nominal.kf == pytest.approx(0.95)        # adaptive kf at its upper clamp
    assert not nominal.saturated
    assert nominal.yaw_moment_achieved >= 0.9 * 2000.0
    printed = allocator(**kw, **PRINTED).step(2000.0, df, 0.0, ay, 20.0, 20.0, 0.0, 0.0)
    assert printed.yaw_moment_achieved < 0.15 * 2000.0
    if df == 0.0 and ay == 0.0:
        q = 4.0 * VEH.bf ** 2
        assert nominal.yaw_moment_achieved == pytest.approx(
            2000.0 * q / (19.0 / 100.0 + q), rel=1e-9)
        assert printed.yaw_moment_achieved == pytest.approx(2000.0 * q / (19.0 + q), rel=1e-9)


def test_speed_keeping_modes():
    step_args = (1000.0, 0.0, 0.0, 2.0, 19.0, 20.0, 0.0, 0.0)
    none = allocator(speed_keeping='none', kf_mode='fixed', **PRINTED).step(*step_args)
    assert none.total_force_demand == 0.0
    w = weights(vertical_loads(VEH, 0.0, 2.0), VEH.m)
    np.testing.assert_allclose(none.force, allocate_closed_form(bx_row(VEH, 0.0), w, 0.5,
                                                                1000.0), rtol=1e-12)
    lp = allocator(speed_keeping='load_proportional', kf_mode='fixed', k_i=0.0,
                   **PRINTED).step(*step_args)
    assert lp.total_force_demand == pytest.approx(VEH.m * 1.0 + 0.015 * MG, rel=1e-12)
    np.testing.assert_allclose(lp.force, none.force + load_proportional_split(
        vertical_loads(VEH, 0.0, 2.0), lp.total_force_demand), rtol=1e-12)
    # Default q_M: (27) of J = kf*Fx'WFx + (1-kf)*q_M*(Bx*Fx - DeltaMz)^2, i.e. (27) with kf
    # replaced by kf' = kf/(kf + (1-kf)*q_M) (the same minimiser, J scaled by a constant).
    q_m = AllocatorParams().moment_row_weight
    kf_eq = 0.5 / (0.5 + 0.5 * q_m)
    none = allocator(speed_keeping='none', kf_mode='fixed').step(*step_args)
    np.testing.assert_allclose(none.force, allocate_closed_form(bx_row(VEH, 0.0), w, kf_eq,
                                                                1000.0), rtol=1e-10)
    lp = allocator(speed_keeping='load_proportional', kf_mode='fixed', k_i=0.0).step(*step_args)
    np.testing.assert_allclose(lp.force, none.force + load_proportional_split(
        vertical_loads(VEH, 0.0, 2.0), lp.total_force_demand), rtol=1e-10)


def test_adaptive_kf_clamps_and_falls_with_fault():
    assert adaptive_kf(0.0, 0.0) == 0.95                  # no evidence -> kf_max
    assert adaptive_kf(0.01, 1.0) == pytest.approx(0.5)   # docs/equations.md 1.11 calibration
    assert adaptive_kf(-0.01, 1.0) == pytest.approx(0.5)  # |beta_hat|
    assert adaptive_kf(0.5, 10.0) == 0.05                 # large fault -> kf_min
    assert adaptive_kf(math.nan, 1.0) == 0.95
    values = [adaptive_kf(0.01, g) for g in np.linspace(0.1, 20.0, 50)]
    assert all(a >= b for a, b in zip(values, values[1:])) and values[0] > values[-1]
    fixed = allocator(kf_mode='fixed', kf_fixed=0.5).step(0.0, 0.0, 0.0, 0.0, 20.0, 20.0,
                                                          0.5, 10.0)
    assert fixed.kf == 0.5
    adaptive = allocator().step(0.0, 0.0, 0.0, 0.0, 20.0, 20.0, 0.5, 10.0)
    assert adaptive.kf == 0.05


# --- limits and re-allocation ------------------------------------------------------------

def test_dead_wheel_share_moves_to_the_others():
    kf, dmz = 0.1, 1000.0   # (23) as printed, so that the numbers are docs/equations.md 1.8 data
    healthy = allocator(kf_mode='fixed', kf_fixed=kf, speed_keeping='none', **PRINTED)
    free = healthy.step(dmz, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0)
    cap = np.full(4, 400.0)
    cap[FR] = 0.0
    dead = healthy.step(dmz, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0, wheel_torque_limit=cap)
    assert dead.force[FR] == 0.0 and dead.torque[FR] == 0.0
    others = [FL, RL, RR]
    assert np.all(np.abs(dead.force[others]) > np.abs(free.force[others]))
    clipped = free.force.copy()
    clipped[FR] = 0.0
    plain = float(bx_row(VEH, 0.0) @ clipped)            # 956 - 0.775*339.7 = 693 N m
    assert abs(dmz - dead.yaw_moment_achieved) < abs(dmz - plain) - 100.0
    # The re-solve is the optimum of J (23) with the dead wheel held at 0.
    bx, w = bx_row(VEH, 0.0), dead.weights
    keep = np.array(others)
    best = allocate_closed_form(bx[keep], w[keep], kf, dmz)
    np.testing.assert_allclose(dead.force[keep], best, rtol=1e-12)
    assert not dead.saturated      # a wheel with a zero limit is unavailable, not saturated


def test_torque_saturation_is_reallocated():
    kf, dmz = 0.05, 5000.0   # (23) as printed (q_M = 1): compared with cost_23 below
    alloc = allocator(kf_mode='fixed', kf_fixed=kf, speed_keeping='none', mu_road=1.0,
                      **PRINTED)
    result = alloc.step(dmz, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0)
    limit = np.minimum(400.0 / VEH.r, 1.0 * vertical_loads(VEH, 0.0, 0.0))
    np.testing.assert_allclose(result.force_limit, limit, rtol=1e-12)
    assert np.all(np.abs(result.force) <= limit * (1 + 1e-12))
    # unconstrained (27): fronts want ~1739 N > 1632.7 N (T_max/r), rears 1418 N < mu*Fz
    w = weights(vertical_loads(VEH, 0.0, 0.0), VEH.m)
    bx = bx_row(VEH, 0.0)
    raw = allocate_closed_form(bx, w, kf, dmz)
    assert np.all(np.abs(raw[[FL, FR]]) > limit[[FL, FR]])
    assert result.saturated and result.saturated_wheels[FL] and result.saturated_wheels[FR]
    assert abs(result.force[FR]) == pytest.approx(400.0 / VEH.r, rel=1e-12)
    assert np.all(np.abs(result.force[[RL, RR]]) > np.abs(raw[[RL, RR]]))
    plain = float(bx @ np.clip(raw, -limit, limit))
    assert dmz - result.yaw_moment_achieved < dmz - plain
    np.testing.assert_allclose(result.torque, VEH.r * result.force, rtol=1e-15)
    # Here the cascade reaches the box-constrained optimum of J (23): the KKT conditions of
    # this convex QP (sufficient, as the Hessian is positive definite), checked on the result
    # instead of an L-BFGS-B stopping point. Zero gradient on the free wheels; on a wheel at
    # +limit (-limit) the gradient is <= 0 (>= 0), i.e. moving it back inside raises J. Same
    # rounding budget as assert_minimiser; the saturated wheels' multipliers are far from 0.
    f = result.force
    g = cost_gradient(f, bx, w, kf, dmz, 1.0)
    tol = ROUNDING_ULPS * EPS * gradient_scale(f, bx, w, kf, dmz, 1.0)
    upper, lower = f >= limit * (1 - 1e-12), f <= -limit * (1 - 1e-12)
    free = ~(upper | lower)
    assert list(free) == [i not in (FL, FR) for i in range(4)]
    assert np.all(np.abs(g[free]) <= tol[free]), (g, tol)
    assert np.all(g[upper] < -1e6 * tol[upper]) and np.all(g[lower] > 1e6 * tol[lower])
    # ... and by cost values: no feasible point near it (random directions projected on the
    # box, step h of assert_minimiser's rule) has a lower J (23) than J's rounding floor allows.
    err = cost_rounding(f, bx, w, kf, dmz, 1.0)
    h = math.sqrt(PROBE_MARGIN * err / (kf * float(np.min(w))))
    j0 = cost_23(f, bx, w, kf, dmz)
    for u in np.random.default_rng(29).normal(size=(32, 4)):
        trial = np.clip(f + h * u / np.linalg.norm(u), -limit, limit)
        assert cost_23(trial, bx, w, kf, dmz) >= j0 - 2.0 * err


def test_allocate_with_limits_passes():
    # One pass = plain clipping; more passes re-allocate.
    bx = bx_row(VEH, 0.0)
    w = np.ones(4)
    limit = np.array([100.0, 1000.0, 1000.0, 1000.0])

    def solve(free, v):
        return allocate_closed_form(bx[free], w[free], 0.05, v[0])

    one, _ = allocate_with_limits(solve, bx[np.newaxis], [2000.0], limit, passes=1)
    three, sat = allocate_with_limits(solve, bx[np.newaxis], [2000.0], limit, passes=3)
    assert abs(one[FL]) == pytest.approx(100.0) and abs(three[FL]) == pytest.approx(100.0)
    np.testing.assert_allclose(one[1:], allocate_closed_form(bx, w, 0.05, 2000.0)[1:])
    assert float(bx @ three) > float(bx @ one) + 50.0
    assert list(sat) == [True, False, False, False]


def _pure_function_step(p: AllocatorParams, yaw_moment, front_steer, ax, ay, vx, v_ref,
                        beta_hat, g1_norm, rear_steer, cap, integral=None):
    """One step of TorqueAllocator written with the public pure functions: the first period,
    or one whose speed integral (after this period's update) is ``integral``."""
    fz = vertical_loads(VEH, ax, ay, p.fz_min_fraction)
    w = weights(fz, VEH.m)
    kf = adaptive_kf(beta_hat, g1_norm, p.kf0, p.kf_min, p.kf_max) \
        if p.kf_mode == 'adaptive' else p.kf_fixed
    bx = bx_row(VEH, front_steer, rear_steer, p.bx_convention)
    fr = force_row(front_steer, rear_steer)
    if integral is None:
        integral = _speed_integral(p, 0.0, [], v_ref - vx)
    total = 0.0 if p.speed_keeping == 'none' else speed_force_demand(
        VEH.m, p.k_v, v_ref, vx, p.f_r, VEH.m * p.k_i * integral)
    t_max = np.full(4, p.torque_limit) if cap is None \
        else np.minimum(p.torque_limit, np.abs(cap))
    limit = np.minimum(t_max / VEH.r, p.mu_road * fz)
    if p.speed_keeping == 'augmented':
        b_s = 0.5 * (VEH.bf + VEH.br)
        rows, demand = np.vstack((fr, bx)), np.array([total, yaw_moment])
        q = p.moment_row_weight * np.array([p.force_row_weight * b_s * b_s, 1.0])

        def solve(free, v):
            return allocate_augmented(rows[:, free], w[free], kf, v, q)
    elif p.speed_keeping == 'load_proportional':
        rows, demand = np.vstack((fr, bx)), np.array([total, yaw_moment])

        def solve(free, v):
            return (load_proportional_split(fz[free], v[0])
                    + allocate_augmented(bx[free], w[free], kf, v[1:], [p.moment_row_weight]))
    else:
        rows, demand = bx[np.newaxis, :], np.array([yaw_moment])

        def solve(free, v):
            return allocate_augmented(bx[free], w[free], kf, v, [p.moment_row_weight])
    force, at_limit = allocate_with_limits(solve, rows, demand, limit, p.passes)
    return dict(torque=VEH.r * force, force=force, vertical_load=fz, weights=w, kf=kf,
                force_limit=limit, saturated_wheels=at_limit, total_force_demand=total,
                yaw_moment_achieved=float(bx @ force), total_force_achieved=float(fr @ force))


def _speed_integral(p: AllocatorParams, integral: float, saturated_forces, error: float,
                    period: float = 0.01) -> float:
    """The speed integral of TorqueAllocator.step's docstring after one period: int(e) dt
    clamped to |m*k_i*int| <= integral_force_max, held while a wheel at its limit pushes the
    way the error asks (``saturated_forces``: the forces at the limit in the last result)."""
    if p.k_i <= 0.0 or p.speed_keeping == 'none':
        return 0.0
    if np.any(np.asarray(saturated_forces) * error > 0.0):
        return integral
    bound = p.integral_force_max / (VEH.m * p.k_i)
    return min(max(integral + error * period, -bound), bound)


@pytest.mark.parametrize('speed_keeping', ['augmented', 'load_proportional', 'none'])
@pytest.mark.parametrize('convention, kf_mode', [('physical', 'adaptive'),
                                                 ('paper_literal', 'fixed')])
def test_step_is_the_pure_functions(speed_keeping, convention, kf_mode):
    # TorqueAllocator.step writes eqs 29, 31, 32', 3'/3, the augmented solve and the
    # saturate/re-solve loop out on floats (speed); the public functions are the reference.
    p = dataclasses.replace(AllocatorParams(), speed_keeping=speed_keeping,
                            bx_convention=convention, kf_mode=kf_mode, mu_road=0.5)
    rng = np.random.default_rng(3)
    saturated = 0
    for k in range(200):
        args = (rng.normal() * 3000.0, rng.normal() * 0.1, rng.normal() * 2.0,
                rng.normal() * 4.0, 20.0 + rng.normal(), 20.0, rng.normal() * 0.02,
                abs(rng.normal()), rng.normal() * 0.05 if k % 2 else 0.0)
        cap = None if k % 3 else np.abs(rng.normal(size=4)) * 400.0 * (rng.random(4) > 0.2)
        got = TorqueAllocator(VEH, p).step(*args, wheel_torque_limit=cap)
        want = _pure_function_step(p, *args, cap)
        for name, value in want.items():
            if name == 'saturated_wheels':
                np.testing.assert_array_equal(got.saturated_wheels, value)
            else:  # summation order (BLAS) only; the 2x2 solve amplifies it a little
                np.testing.assert_allclose(getattr(got, name), value, rtol=1e-9, atol=1e-9,
                                           err_msg=name)
        assert got.saturated == bool(np.any(want['saturated_wheels']))
        saturated += got.saturated
    assert saturated > 20  # the re-allocation passes were exercised


# --- the compiled kernel (allocation_kernel) against the readable numpy forms ---------------
#
# TorqueAllocator.step runs the numba kernel allocation_step. Against the numpy functions:
# * Fz, w, kf, the limits, the speed integral and the total-force demand are the same scalar
#   formulas in the same order: equal to the last bit.
# * The forces differ by rounding only: the Gram matrix Ba*W^-1*Ba' and the reduced demand are
#   sums of <= 4 terms taken in another order (BLAS), <= 4*eps of their |terms| each
#   (Higham 2002, sec. 3.1); the 2x2 solve (LAPACK gesv against the written-out LU, both
#   backward stable) carries that to the forces times the condition number kappa of the
#   matrix it solves. So |dFx| <= c*kappa*eps*F, F the largest force limit of the period
#   (every force either sits at a limit, where both clip to the same number, or is below
#   it), with c a few units: measured c <= 0.5 on these sequences (kappa up to 7e3);
#   KERNEL_ULPS = 16 is 30x that. One-row problems (kappa = 1) measured 0.
KERNEL_ULPS = 16.0


def _gram_condition(p: AllocatorParams, result, front_steer: float, rear_steer: float) -> float:
    """Largest condition number of the augmented Gram matrix over the sets of available
    wheels a re-solve pass can be left with (1 for the one-row modes)."""
    if p.speed_keeping != 'augmented':
        return 1.0
    rows = np.vstack((force_row(front_steer, rear_steer),
                      bx_row(VEH, front_steer, rear_steer, p.bx_convention)))
    b_s = 0.5 * (VEH.bf + VEH.br)
    ridge = np.diag(result.kf / (1.0 - result.kf)
                    / (p.moment_row_weight * np.array([p.force_row_weight * b_s * b_s, 1.0])))
    available = np.flatnonzero(result.force_limit > 1e-9)
    kappa = 1.0
    for n in range(1, available.size + 1):
        for wheels in itertools.combinations(available, n):
            a = rows[:, list(wheels)]
            kappa = max(kappa, np.linalg.cond((a / result.weights[list(wheels)]) @ a.T + ridge))
    return kappa


@pytest.mark.parametrize('speed_keeping', ['augmented', 'load_proportional', 'none'])
@pytest.mark.parametrize('convention, kf_mode, passes, changes', [
    ('physical', 'adaptive', 3, {}), ('paper_literal', 'fixed', 1, {}),
    ('physical', 'fixed', 10, {'force_row_weight': 1.0, **PRINTED})])
def test_kernel_sequences_are_the_numpy_forms(speed_keeping, convention, kf_mode, passes,
                                              changes):
    # 150 periods of one allocator (the speed integral and its anti-windup carry over), with
    # saturating moments, dead motors and random caps, against the numpy functions.
    p = dataclasses.replace(AllocatorParams(), speed_keeping=speed_keeping,
                            bx_convention=convention, kf_mode=kf_mode, passes=passes,
                            mu_road=0.5, integral_force_max=1000.0, **changes)
    alloc = TorqueAllocator(VEH, p)
    rng = np.random.default_rng(31)
    integral, at_limit_forces = 0.0, np.zeros(0)
    held = saturated = 0
    for k in range(150):
        args = (rng.normal() * (15000.0 if k % 5 == 0 else 3000.0), rng.normal() * 0.1,
                rng.normal() * 2.0, rng.normal() * 4.0, 20.0 + rng.normal(), 20.0,
                rng.normal() * 0.02, abs(rng.normal()), rng.normal() * 0.05 if k % 2 else 0.0)
        cap = None if k % 4 else np.array([400.0, 0.0, 400.0, 400.0]) if k % 8 \
            else np.abs(rng.normal(size=4)) * 300.0
        got = alloc.step(*args, wheel_torque_limit=cap)
        new_integral = _speed_integral(p, integral, at_limit_forces, args[5] - args[4])
        held += new_integral == integral != 0.0
        integral = new_integral
        want = _pure_function_step(p, *args, cap, integral=integral)
        assert alloc.speed_integral == integral
        for name in ('vertical_load', 'weights', 'force_limit', 'saturated_wheels'):
            np.testing.assert_array_equal(getattr(got, name), want[name], err_msg=name)
        assert got.kf == want['kf'] and got.total_force_demand == want['total_force_demand']
        tol = KERNEL_ULPS * EPS * _gram_condition(p, got, args[1], args[8]) \
            * float(np.max(want['force_limit']))
        np.testing.assert_allclose(got.force, want['force'], rtol=0.0, atol=tol)
        np.testing.assert_allclose(got.torque, want['torque'], rtol=0.0, atol=VEH.r * tol)
        bx = bx_row(VEH, args[1], args[8], convention)
        assert abs(got.yaw_moment_achieved - want['yaw_moment_achieved']) \
            <= np.sum(np.abs(bx)) * tol
        assert abs(got.total_force_achieved - want['total_force_achieved']) <= 4.0 * tol
        at_limit_forces = want['force'][want['saturated_wheels']]
        saturated += got.saturated
    assert saturated > 30   # the re-solve passes and the anti-windup were exercised
    assert held > 0 or speed_keeping == 'none'


def test_kernel_runs_inside_compiled_code():
    # The kernel is plain njit code: a compiled loop (the future fused period loop) that calls
    # it on the allocator's own arrays gets what TorqueAllocator.step returns, to the bit.
    numba = pytest.importorskip('numba')
    from ftc_allocator import allocation_kernel as ak

    @numba.njit
    def run(k, state, inputs, cap, out):
        n = inputs.shape[0]
        scalars = np.empty((n, 6))
        for j in range(n):
            x = inputs[j]
            status, kf, moment, total, force_total, bits = ak.allocation_step(
                k, state, out[j], cap, j % 3 == 0, x[0], x[1], x[2], x[3], x[4], x[5], x[6],
                x[7], x[8])
            scalars[j, 0], scalars[j, 1], scalars[j, 2] = status, kf, moment
            scalars[j, 3], scalars[j, 4], scalars[j, 5] = total, force_total, bits
        return scalars

    p = dataclasses.replace(AllocatorParams(), mu_road=0.5)
    rng = np.random.default_rng(5)
    inputs = np.column_stack((rng.normal(size=60) * 8000.0, rng.normal(size=60) * 0.1,
                              rng.normal(size=(60, 2)) * 3.0, 19.0 + rng.normal(size=60),
                              np.full(60, 20.0), rng.normal(size=60) * 0.02,
                              np.abs(rng.normal(size=60)), np.zeros(60)))
    inputs[7, 0] = math.nan   # an invalid period
    cap = np.array([400.0, 0.0, 100.0, 400.0])
    compiled = TorqueAllocator(VEH, p)
    out = np.zeros((60, ak.N_OUT, 4))
    scalars = run(compiled._consts, compiled._state, inputs, cap, out)
    alloc = TorqueAllocator(VEH, p)
    for j in range(60):
        r = alloc.step(*inputs[j], wheel_torque_limit=cap if j % 3 == 0 else None)
        assert scalars[j, 0] == (ak.OK if r.valid else ak.INVALID_INPUT)
        if r.valid:
            np.testing.assert_array_equal(out[j], np.vstack((r.torque, r.force,
                                                             r.vertical_load, r.weights,
                                                             r.force_limit)))
            assert tuple(scalars[j, 1:5]) == (r.kf, r.yaw_moment_achieved,
                                              r.total_force_demand, r.total_force_achieved)
            assert scalars[j, 5] == sum(1 << i for i in range(4) if r.saturated_wheels[i])
    assert compiled.speed_integral == alloc.speed_integral != 0.0


def test_kernel_sums_as_the_interpreter_did():
    # The re-solve's reduced demand and eq 30's load sum were sum() calls in the float code;
    # CPython 3.12 compensates sum() of floats (Neumaier), 3.11 adds left to right. The kernel
    # follows the interpreter it is packed on (K_COMPENSATED_SUM), so its results stay those
    # of the float code to the bit on both.
    from ftc_allocator import allocation_kernel as ak

    def kernel_sum(values, compensated):
        total = comp = 0.0
        for x in values:
            total, comp = ak._sum_add(total, comp, x, compensated)
        return ak._sum_end(total, comp)

    # CPython 3.12's own examples of the change, and plain left-to-right sums
    assert kernel_sum([0.1] * 10, True) == 1.0 and kernel_sum([1e16, 1.0, -1e16], True) == 1.0
    assert kernel_sum([0.1] * 10, False) == 0.9999999999999999
    assert kernel_sum([1e16, 1.0, -1e16], False) == 0.0
    compensated = sys.version_info >= (3, 12)
    rng = np.random.default_rng(11)
    for n in range(1, 5):
        for _ in range(100):
            values = (rng.normal(size=n) * 10.0 ** rng.integers(-3, 4, size=n)).tolist()
            values.append(-math.fsum(values[1:]))   # cancellation
            assert kernel_sum(values, compensated) == sum(values), values


def test_zero_wheel_load_raises_and_keeps_the_state():
    # fz_min_fraction = 0 lets a lifted wheel reach Fz = 0, where w = m*g/(4*Fz) (31) is
    # undefined: the float code raised ZeroDivisionError before touching the state; so does
    # the kernel's wrapper.
    alloc = allocator(fz_min_fraction=0.0)
    alloc.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)
    before, last = alloc.speed_integral, alloc.last
    with pytest.raises(ZeroDivisionError, match='float division by zero'):
        alloc.step(0.0, 0.0, 0.0, 50.0, 18.0, 20.0, 0.0, 0.0)
    assert alloc.speed_integral == before and alloc.last is last


def test_friction_limit_follows_the_loads():
    result = allocator(mu_road=0.5).step(0.0, 0.0, 0.0, 4.0, 20.0, 20.0, 0.0, 0.0)
    np.testing.assert_allclose(result.force_limit,
                               np.minimum(400.0 / VEH.r, 0.5 * result.vertical_load))
    assert result.force_limit[FR] > result.force_limit[FL]


# --- speed integral, validation, purity ----------------------------------------------------

def test_speed_integral_anti_windup_and_reset():
    alloc = allocator(k_i=0.2, integral_force_max=500.0)
    for _ in range(2000):   # 20 s at 2 m/s error: 40 m unclamped, clamp 500/(800*0.2) = 3.125 m
        result = alloc.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)
    assert alloc.speed_integral == pytest.approx(500.0 / (VEH.m * 0.2), rel=1e-12)
    assert result.total_force_demand == pytest.approx(
        VEH.m * 2.0 + 0.015 * MG + 500.0, rel=1e-12)
    alloc.reset()
    assert alloc.speed_integral == 0.0 and alloc.last is None
    # Conditional integration: with every wheel at +limit (tiny torque limit) the error is
    # not integrated; once the limits are lifted it is.
    alloc = allocator(k_i=0.2, torque_limit=1.0)
    for _ in range(10):
        result = alloc.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)
    assert result.saturated and alloc.speed_integral == pytest.approx(0.02, rel=1e-12)
    alloc.set_params(dataclasses.replace(alloc.params, torque_limit=400.0))
    alloc.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)     # last result still saturated
    alloc.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)
    assert alloc.speed_integral == pytest.approx(0.04, rel=1e-12)
    # A k_i change keeps the integral force m*k_i*int(e) (bumpless parameter update).
    force_before = VEH.m * alloc.params.k_i * alloc.speed_integral
    alloc.set_params(dataclasses.replace(alloc.params, k_i=0.05))
    assert VEH.m * 0.05 * alloc.speed_integral == pytest.approx(force_before, rel=1e-12)
    # k_i = 0 is the printed P law: no integral at all
    p_only = allocator(k_i=0.0)
    p_only.step(0.0, 0.0, 0.0, 0.0, 18.0, 20.0, 0.0, 0.0)
    assert p_only.speed_integral == 0.0


def test_non_finite_inputs_give_zero_torque():
    alloc = allocator()
    result = alloc.step(math.nan, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0)
    assert not result.valid and np.all(result.torque == 0.0) and alloc.invalid_inputs == 1
    result = alloc.step(0.0, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0,
                        wheel_torque_limit=[1.0, 2.0, 3.0])
    assert not result.valid and alloc.invalid_inputs == 2
    result = alloc.step(0.0, 0.0, 0.0, 0.0, 20.0, 20.0, 0.0, 0.0)
    assert result.valid
    with pytest.raises(ValueError):   # results are read-only (alloc.last is shared)
        result.force[0] = 1.0


@pytest.mark.parametrize('changes', [
    {'kf_mode': 'auto'}, {'bx_convention': 'literal'}, {'speed_keeping': 'pi'},
    {'kf_min': 0.0}, {'kf_max': 1.0}, {'kf_min': 0.6, 'kf_max': 0.5}, {'kf_fixed': 1.5},
    {'k_i': -1.0}, {'torque_limit': 0.0}, {'mu_road': math.nan}, {'passes': 0},
    {'passes': 2.0}, {'force_row_weight': 0.0}, {'moment_row_weight': 0.0},
    {'moment_row_weight': -1.0}, {'moment_row_weight': math.inf}, {'fz_min_fraction': 1.0}])
def test_params_are_validated(changes):
    with pytest.raises(ValueError):
        dataclasses.replace(AllocatorParams(), **changes)


def test_duck_typed_vehicle_and_bad_period():
    from types import SimpleNamespace
    veh = SimpleNamespace(m=800.0, lf=0.795, lr=0.975, bf=0.775, br=0.775, r=0.245, h=0.5)
    a = TorqueAllocator(veh).step(1000.0, 0.1, 0.0, 1.0, 20.0, 20.0, 0.0, 0.0)
    b = TorqueAllocator(VEH).step(1000.0, 0.1, 0.0, 1.0, 20.0, 20.0, 0.0, 0.0)
    np.testing.assert_allclose(a.torque, b.torque, rtol=1e-12)
    with pytest.raises(ValueError):
        TorqueAllocator(VEH, period=0.0)


def test_module_does_not_import_rclpy():
    code = 'import sys, ftc_allocator.allocation; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)


# --- on the plant --------------------------------------------------------------------------

def _straight_run(duration: float, **changes) -> np.ndarray:
    """vx [m/s] of a straight 20 m/s run on the vehicle_sim plant, steer 0, DeltaMz = 0."""
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario('chen2019_case1_lane_change_nofault'))
    alloc = TorqueAllocator(sim.vehicle, dataclasses.replace(AllocatorParams(), **changes),
                            period=sim.period)
    vx = []
    for _ in range(int(round(duration / sim.period))):
        out = sim.outputs()
        vx.append(out.truth.vx)
        res = alloc.step(0.0, 0.0, out.measurement.ax, out.measurement.ay, out.truth.vx,
                         out.reference_speed, 0.0, 0.0)
        sim.step(PlantInputs(front_steer=0.0, wheel_torque=res.torque))
    return np.array(vx)


def test_speed_keeping_holds_vx_on_the_plant():
    pytest.importorskip('vehicle_sim.simulation')
    # P law only: the wheel viscous loss (4*f_i*vx/r^2 = 266 N) leaves e = 266/(m*k_v*s_F)
    # ~ 0.33 m/s; the integral removes it (measured 0.05 m/s at 20 s, 5e-4 at 60 s).
    p_only = 20.0 - _straight_run(30.0, k_i=0.0)
    with_i = 20.0 - _straight_run(30.0)
    assert 0.25 < p_only[-1] < 0.45
    assert abs(with_i[-1]) < 0.03
    assert np.abs(with_i).max() < 0.35      # the initial dip before the integral builds up


def test_isolated_failed_motor_gets_no_torque_and_the_others_take_its_share():
    """docs/equations.md 3.7: a motor the monitor isolates as failed (any motor fault kind) is
    capped at 0 N m; the re-allocation gives the yaw moment and the speed-keeping force to the
    other three wheels; any other isolation (or none) leaves the allocation as it is."""
    from types import SimpleNamespace

    from ftc_allocator.stages import isolated_wheel_caps
    from ftc_common.vehicle import vehicle_params
    from ftc_common.wheels import WHEELS

    def status(actuator, kind):
        return SimpleNamespace(failed_actuator=actuator, fault_kind=kind)
    assert isolated_wheel_caps(None, 400.0) is None
    assert isolated_wheel_caps(status('', ''), 400.0) is None
    assert isolated_wheel_caps(status('front_steer', 'steer_stuck'), 400.0) is None
    assert isolated_wheel_caps(status('body', 'dynamic_input'), 400.0) is None
    caps = isolated_wheel_caps(status('rear_left', 'motor_loss'), 400.0)
    assert caps[WHEELS.index('rear_left')] == 0.0 and sorted(caps)[1:] == [400.0] * 3
    alloc = TorqueAllocator(vehicle_params('chen2019'))
    limit = alloc.params.torque_limit
    args = (800.0, 0.02, 0.3, 2.0, 18.0, 20.0, 0.01, 0.1)
    free = alloc.step(*args)
    alloc.reset()
    capped = alloc.step(*args, wheel_torque_limit=isolated_wheel_caps(status('front_left', 'motor_dead'), limit))
    assert capped.torque[WHEELS.index('front_left')] == 0.0 and free.torque[0] != 0.0
    # the moment is still met: the kf trade-off of eq 23 achieves a little more or less of
    # it with three wheels (here +4 %; 10 % bounds it) and the other three take the load
    assert capped.valid
    assert capped.yaw_moment_achieved == pytest.approx(free.yaw_moment_achieved, rel=0.1)
    others = [i for i in range(4) if i != WHEELS.index('front_left')]
    assert np.abs(capped.torque[others]).sum() > np.abs(free.torque[others]).sum()
