"""
Tests of fault_monitor.tree_detector (seed 002's DFTL, docs/equations.md 3.3) and
fault_monitor.features: the weighted Gini / information gain / diagnostic rate against hand
computations, the sklearn tree splitting where eq 11 says it should, and the frame features.
"""
from __future__ import annotations

from fault_monitor.features import (FEATURES, causal_mean, frame_features,
                                    frame_labels, frame_stride)
from fault_monitor.tree_detector import (TreeDetector, TreeParams, balanced_weights,
                                         diagnostic_rate, gini, information_gain)
from ftc_common.vehicle import vehicle_params
import numpy as np
import pytest

VEHICLE = vehicle_params('chen2019')


def test_weighted_gini_by_hand():
    # weights 1, 1, 2 with labels F, F, T: class weight fractions 0.5 / 0.5 -> 1 - 0.25 - 0.25
    assert gini([False, False, True], [1, 1, 2]) == pytest.approx(0.5)
    # unweighted the same frames give 1 - (2/3)^2 - (1/3)^2 = 4/9
    assert gini([False, False, True], [1, 1, 1]) == pytest.approx(4 / 9)
    assert gini([True, True], [1, 3]) == 0.0


def test_information_gain_by_hand():
    y = np.array([False, False, True, True])
    w = np.array([1.0, 1.0, 1.0, 3.0])
    # parent: p1 = 4/6 -> 1 - (4/6)^2 - (2/6)^2 = 4/9; a pure split recovers all of it
    assert information_gain(y, w, [True, True, False, False]) == pytest.approx(4 / 9)
    # left {F, T(1)}: W 2, gini 0.5; right {F, T(3)}: W 4, p1 3/4, gini 0.375
    expected = 4 / 9 - (2 / 6) * 0.5 - (4 / 6) * 0.375
    assert information_gain(y, w, [True, False, True, False]) == pytest.approx(expected)


def test_diagnostic_rate_eq14():
    # weighted misclassification: the misclassified frames weigh 2 + 1 of 10
    assert diagnostic_rate([True, False, True, False], [False, False, True, True],
                           [2, 3, 4, 1]) == pytest.approx(0.3)


def test_balanced_weights():
    w = balanced_weights([True, False, False, False])
    assert w.tolist() == [2.0, 2 / 3, 2 / 3, 2 / 3]
    assert w[:1].sum() == pytest.approx(w[1:].sum())     # each class weighs n/2


def test_tree_splits_where_eq11_is_largest():
    # Two features; only x0 separates the classes, at 0.5. The root split the tree picks must
    # be the one our eq-11 information gain ranks first (the tree IS weighted-Gini CART).
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (400, 2))
    y = X[:, 0] > 0.5
    y[rng.random(400) < 0.05] ^= True               # 5 % label noise
    tree = TreeDetector(TreeParams(max_depth=1, min_samples_leaf=1), ['x0', 'x1']).fit(X, y)
    root = tree.tree.tree_
    feature, threshold = int(root.feature[0]), float(root.threshold[0])
    w = balanced_weights(y)
    best = max(((f, t) for f in (0, 1) for t in np.unique(X[:, f])[:-1]),
               key=lambda ft: information_gain(y, w, X[:, ft[0]] <= ft[1]))
    assert feature == best[0] == 0
    assert threshold == pytest.approx(best[1], abs=1e-3)    # sklearn splits at the midpoint
    assert tree.importances()['x0'] == pytest.approx(1.0)


def test_tree_alarm_latches_with_debounce():
    X = np.array([[0.0], [1.0], [0.0], [1.0], [1.0], [0.0]])
    y = X[:, 0] > 0.5
    tree = TreeDetector(TreeParams(max_depth=1, min_samples_leaf=1, debounce_frames=2)).fit(X, y)
    assert tree.classify(X).tolist() == y.tolist()
    assert tree.alarm_index(tree.classify(X)) == 4           # second of two faulty frames
    with pytest.raises(ValueError, match='both classes'):
        TreeDetector().fit(X, np.ones(6, bool))


def _series(n: int, period: float) -> dict:
    t = np.arange(n) * period
    g = np.zeros((n, 4))
    g[:, 1] = 2.0
    g[:, 0] = -1.0
    return {'lateral_offset': np.linspace(-0.1, 0.1, n), 'heading_error': np.full(n, -0.02),
            'g_hat': g, 'yaw_rate': np.full(n, 0.3), 'speed': np.full(n, 20.0),
            'curvature': np.full(n, 0.01), 'output_error': np.full((n, 3), 0.1),
            'position': np.column_stack((20.0 * t, np.zeros(n))),   # 20 m/s straight ahead
            'front_steer_measured': np.full(n, 0.05), 'front_steer_command': np.full(n, 0.05),
            'wheel_torque_applied': np.full((n, 4), 100.0),
            'wheel_torque_command': np.full((n, 4), 100.0)}


def test_frame_features_by_hand():
    period, n = 0.01, 11
    stride = frame_stride(period)
    assert stride == 5
    series = _series(n, period)
    # no command: the healthy actuator model stays centred at 0 N m, so the residuals are
    # what the actuators report: one motor delivers -60 N m, the wheels steer 0.03 rad
    series['front_steer_command'][:] = 0.0
    series['wheel_torque_command'][:] = 0.0
    series['wheel_torque_applied'][:] = 0.0
    series['wheel_torque_applied'][:, 2] = -60.0
    series['front_steer_measured'][:] = 0.03
    F = frame_features(series, period, stride, VEHICLE)
    assert F.shape == (3, len(FEATURES))
    col = {name: F[:, i] for i, name in enumerate(FEATURES)}
    assert col['abs_lateral_residual'].tolist() == pytest.approx([0.1, 0.0, 0.1])
    assert col['abs_heading_error'] == pytest.approx(0.02)
    assert col['g_hat_norm'] == pytest.approx(np.sqrt(5.0))
    assert col['g_hat_norm_mean'] == pytest.approx(np.sqrt(5.0))
    assert col['abs_g_hat_sideslip'] == pytest.approx(1.0)
    assert col['abs_g_hat_yaw'] == pytest.approx(2.0)
    assert col['abs_yaw_rate_error'] == pytest.approx(0.1)         # 0.3 - 20 * 0.01
    assert col['abs_reference_lateral_accel'] == pytest.approx(4.0)  # 20^2 * 0.01
    assert col['output_error_norm'] == pytest.approx(0.1 * np.sqrt(3))
    assert col['steer_residual'] == pytest.approx(0.03)
    assert col['torque_residual'] == pytest.approx(60.0)
    # constant residuals: their 0.1 s means are the same, signed
    assert col['steer_residual_mean'] == pytest.approx(0.03)
    assert col['g_hat_yaw_mean'] == pytest.approx(2.0)
    assert col['torque_residual_mean_rear_left'] == pytest.approx(-60.0)
    assert col['torque_residual_mean_front_left'] == pytest.approx(0.0)
    assert col['torque_residual_mean_max'] == pytest.approx(60.0)
    # no model output to scale: the residual gains are 0
    assert col['steer_residual_gain'] == pytest.approx(0.0)
    assert col['torque_residual_gain'] == pytest.approx(0.0)
    # (20 m/s * 0.05 s)^2 from the second frame on; the first has no frame before it
    assert col['displacement_divergence'].tolist() == pytest.approx([0.0, 1.0, 1.0])
    short = dict(series, lateral_offset=series['lateral_offset'][:-1])
    with pytest.raises(ValueError, match='one value per control period'):
        frame_features(short, period, stride, VEHICLE)
    with pytest.raises(ValueError, match='missing series g_hat'):
        frame_features({k: v for k, v in series.items() if k != 'g_hat'}, period, stride, VEHICLE)
    with pytest.raises(ValueError, match='not a multiple'):
        frame_stride(0.03)


def test_causal_mean_and_labels():
    assert causal_mean([1.0, 3.0, 5.0, 7.0], 2).tolist() == [1.0, 2.0, 4.0, 6.0]
    assert frame_labels([0.0, 0.05, 0.1], 0.05).tolist() == [False, True, True]
    assert frame_labels([0.0, 0.05], None).tolist() == [False, False]


def test_residual_gains_tell_a_gain_from_a_loss():
    """A steering that turns 1.5x the model's angle has a steer residual gain of 0.5 (less the
    regularisation: 0.05^2 / (0.05^2 + eps^2) of it); a motor delivering 30 % of its torque
    a torque residual gain of -0.7 (as much less) on that wheel, the one of the largest mean
    residual."""
    from ftc_common.actuator_model import ActuatorModel
    from fault_monitor.features import STEER_GAIN_EPS, TORQUE_GAIN_EPS

    period, n = 0.01, 301
    series = _series(n, period)
    series['front_steer_command'][:] = 0.05
    series['wheel_torque_command'][:] = 200.0
    angle, torque = ActuatorModel(VEHICLE, 1e-3, 10).response(series['front_steer_command'][:-1],
                                                              series['wheel_torque_command'][:-1])
    series['front_steer_measured'] = 1.5 * angle
    applied = torque.copy()
    applied[:, 3] *= 0.3
    series['wheel_torque_applied'] = applied
    F = frame_features(series, period, frame_stride(period), VEHICLE)
    col = {name: F[-1, i] for i, name in enumerate(FEATURES)}
    assert col['steer_residual_gain'] == pytest.approx(0.5 * 0.05 ** 2 / (0.05 ** 2 + STEER_GAIN_EPS ** 2), rel=1e-3)
    assert col['torque_residual_gain'] == pytest.approx(
        -0.7 * 200.0 ** 2 / (200.0 ** 2 + TORQUE_GAIN_EPS ** 2), rel=1e-3)
    assert col['torque_residual_mean_rear_right'] == pytest.approx(-140.0, rel=1e-3)


def test_z_features_measure_the_mean_in_standard_errors_of_the_noise():
    """The steer residual is white noise of 1 mrad plus a 3 mrad offset: the online noise
    estimate (median sample-to-sample change / (0.6745 sqrt 2)) finds the 1 mrad, so the z
    feature is the 0.2 s mean (20 samples) over its standard error: 3 sqrt(20) ~ 13.4. The
    tolerance is the sampling error of a median of 49 changes (about 15 % of sigma, 2.5 of
    its standard deviations) and of the mean."""
    period, n = 0.01, 401
    rng = np.random.default_rng(11)
    series = _series(n, period)
    series['front_steer_command'][:] = 0.0
    series['wheel_torque_command'][:] = 0.0
    series['front_steer_measured'] = 0.003 + rng.normal(0.0, 0.001, n)
    series['wheel_torque_applied'] = rng.normal(0.0, 4.0, (n, 4))
    F = frame_features(series, period, frame_stride(period), VEHICLE)
    col = {name: F[10:, i] for i, name in enumerate(FEATURES)}
    assert np.median(col['steer_residual_z']) == pytest.approx(3.0 * np.sqrt(20), rel=0.2)
    # pure noise on the torques: z of the worst of four wheels stays a few units
    assert np.all(np.abs(col['torque_residual_z']) < 5.0)
