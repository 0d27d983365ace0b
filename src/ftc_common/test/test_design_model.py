"""Seed-000 design model (eq 11, eq 17) against the docs/equations.md 1.4 reference values."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from ftc_common.design_model import (
    A, B, B1, B1_inv, B_rear, C, Coefficients, coefficients, DesignParams, E, f, V_MIN)
from ftc_common.vehicle import load_vehicle_params

P = DesignParams()


def test_defaults_are_table1_and_match_the_vehicle_file():
    assert DesignParams.from_vehicle(load_vehicle_params('chen2019')) == P
    assert (P.m, P.Iz, P.lf, P.lr, P.Cf, P.Cr) == (800.0, 1000.0, 0.795, 0.975, 6e4, 4e4)
    assert (P.bf, P.br, P.r, P.h) == (0.775, 0.775, 0.245, 0.5)


def test_from_vehicle_applies_tyre_factor():
    # docs/equations.md 1.2: with tyre_factor 2 the axle stiffnesses are 2*Cf, 2*Cr everywhere.
    p = load_vehicle_params('chen2019', {'tyre_factor': 2.0})
    d = DesignParams.from_vehicle(p)
    assert (d.Cf, d.Cr) == (120000.0, 80000.0)
    duck = SimpleNamespace(m=800.0, Iz=1000.0, lf=0.795, lr=0.975, Cf=6e4, Cr=4e4,
                           tyre_factor=1.0, bf=0.775, br=0.775, r=0.245, h=0.5)
    assert DesignParams.from_vehicle(duck) == P


def test_reference_coefficients_at_20_mps():
    # docs/equations.md 1.4 reference values (vx = 20 m/s, tyre_factor 1); the printed values are
    # exact decimals, so a 1e-12 relative tolerance only absorbs floating-point rounding.
    c = coefficients(P, 20.0)
    expected = dict(a1=-6.25, a2=-1.0271875, a3=-8.7, a4=-3.797325, b1=3.75, b2=47.7,
                    b3=1.0e-3, vx=20.0)
    for name, value in expected.items():
        assert getattr(c, name) == pytest.approx(value, rel=1e-12), name


def test_reference_eigenvalues_and_b1_inverse():
    c = coefficients(P, 20.0)
    # 1.4 prints the eigenvalues to 3 decimals.
    eig = np.sort(np.linalg.eigvals(A(c)[:2, :2]).real)
    np.testing.assert_allclose(eig, [-8.255, -1.792], atol=5e-4)
    # 1.4 prints inv(B1) = [0.26667 0; -12720 1000] (0.26667 rounded to 5 decimals).
    np.testing.assert_allclose(B1_inv(c), [[0.26667, 0.0], [-12720.0, 1000.0]], atol=5e-6)
    np.testing.assert_allclose(B1(c) @ B1_inv(c), np.eye(2), atol=1e-12)
    np.testing.assert_array_equal(B1(c), [[3.75, 0.0], [47.7, 1e-3]])


def test_matrices_shapes_and_structure():
    c = coefficients(P, 20.0)
    np.testing.assert_array_equal(C, [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert not C.flags.writeable
    np.testing.assert_array_equal(B(c), [[3.75, 0.0], [47.7, 1e-3], [0, 0], [0, 0]])
    np.testing.assert_array_equal(A(c)[2:], [[0, 1, 0, 0], [20, 0, 20, 0]])
    np.testing.assert_array_equal(E(c), [0, 0, -20, 0])


def test_f_values_and_affine_form():
    c = coefficients(P, 20.0)
    x = np.array([0.01, 0.1, -0.02, 0.5])
    rho = 0.004
    # Hand-computed from eq 11: [a1*b + a2*g, a3*b + a4*g, g - vx*rho, vx*(psi + b)].
    np.testing.assert_allclose(
        f(x, rho, c),
        [-0.0625 - 0.10271875, -0.087 - 0.3797325, 0.1 - 0.08, 20.0 * (-0.01)], rtol=1e-14)
    np.testing.assert_allclose(f(x, rho, c), A(c) @ x + E(c) * rho, rtol=1e-14)


def test_A_is_the_jacobian_of_f():
    c = coefficients(P, 13.7)
    x = np.array([0.02, -0.1, 0.03, -0.4])
    h = 1e-6
    jac = np.column_stack([(f(x + h * e, 0.01, c) - f(x - h * e, 0.01, c)) / (2 * h)
                           for e in np.eye(4)])
    np.testing.assert_allclose(jac, A(c), atol=1e-8)


def test_speed_dependence_and_clamp():
    c10, c20 = coefficients(P, 10.0), coefficients(P, 20.0)
    assert c10.a1 == pytest.approx(2 * c20.a1) and c10.b1 == pytest.approx(2 * c20.b1)
    assert c10.a3 == c20.a3 and c10.b2 == c20.b2 and c10.b3 == c20.b3  # speed independent
    # Below v_min (1 m/s) the model is evaluated at v_min, also in the kinematic rows.
    assert coefficients(P, 0.0) == coefficients(P, -3.0) == coefficients(P, V_MIN)
    assert coefficients(P, 0.0).vx == V_MIN
    assert coefficients(P, 0.5, v_min=0.25).vx == 0.5
    with pytest.raises(ValueError):
        coefficients(P, float('nan'))


def test_open_loop_stable_below_critical_speed():
    # docs/equations.md 1.2: oversteering car, critical speed 32.9 m/s (tyre_factor 1).
    for vx, stable in ((20.0, True), (32.0, True), (34.0, False)):
        eig = np.linalg.eigvals(A(coefficients(P, vx))[:2, :2]).real
        assert (eig.max() < 0.0) == stable, vx


def test_rear_steer_column():
    # docs/equations.md 4.3 item 1: alpha_r = d_r - beta + lr*gamma/vx adds [Cr/(m*vx), -Cr*lr/Iz]:
    # at 20 m/s 40000/(800*20) = 2.5 1/s and -40000*0.975/1000 = -39 1/s^2.
    c = coefficients(P, 20.0)
    np.testing.assert_allclose(B_rear(c), [2.5, -39.0, 0.0, 0.0], rtol=1e-14)
    assert (c.b4, c.b5) == (B_rear(c)[0], B_rear(c)[1])
    # A rear angle acts on the rear tyre like a sideslip of -d_r on the rear axle alone: it is
    # minus the Cr part of A's beta column (the Cf part is the front axle's).
    front_only = coefficients(dataclasses.replace(P, Cr=1e-9), 20.0)
    np.testing.assert_allclose(B_rear(c)[:2], -(A(c)[:2, 0] - A(front_only)[:2, 0]),
                               rtol=1e-9)
    # scales with 1/vx in the beta row only, with the tyre factor in both rows
    c10 = coefficients(P, 10.0)
    assert c10.b4 == pytest.approx(2 * c.b4) and c10.b5 == c.b5
    c2 = coefficients(DesignParams.from_vehicle(load_vehicle_params('chen2019',
                                                                    {'tyre_factor': 2.0})), 20.0)
    np.testing.assert_allclose(B_rear(c2), 2 * B_rear(c), rtol=1e-14)
    # in-phase rear steer (left) pushes the rear left: sideslip rate up, yaw rate down
    assert c.b4 > 0.0 > c.b5
    # eq 11's coefficients are unchanged; a hand-built Coefficients has no rear column
    hand = Coefficients(a1=c.a1, a2=c.a2, a3=c.a3, a4=c.a4, b1=c.b1, b2=c.b2, b3=c.b3, vx=c.vx)
    np.testing.assert_array_equal(B_rear(hand), np.zeros(4))
    np.testing.assert_array_equal(B(hand), B(c))


def test_validation():
    with pytest.raises(ValueError, match='Cf'):
        DesignParams(Cf=0.0)
    with pytest.raises(ValueError, match='m'):
        dataclasses.replace(P, m=float('inf'))


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_common.design_model; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, '-c', code], check=True)
