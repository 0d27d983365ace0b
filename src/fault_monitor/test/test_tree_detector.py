"""
Tests of fault_monitor.tree_detector (seed 002's DFTL, docs/equations.md 3.3) and
fault_monitor.features: the weighted Gini / information gain / diagnostic rate against hand
computations, the sklearn tree splitting where eq 11 says it should, and the frame features.
"""
from __future__ import annotations

from fault_monitor.features import (FEATURES, causal_mean, first_order_response, frame_features,
                                    frame_labels, frame_stride)
from fault_monitor.tree_detector import (TreeDetector, TreeParams, balanced_weights,
                                         diagnostic_rate, gini, information_gain)
import numpy as np
import pytest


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
    series['wheel_torque_applied'][:, 2] = 40.0       # one motor delivers 40 of 100 N m
    series['front_steer_measured'][:] = 0.08          # the wheels steer 0.03 rad more
    F = frame_features(series, period, stride, steer_tau=0.03, motor_tau=0.02)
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
    # constant commands: the lag models sit on them, the residuals are the faults themselves
    assert col['steer_residual'] == pytest.approx(0.03)
    assert col['torque_residual'] == pytest.approx(60.0)
    # (20 m/s * 0.05 s)^2 from the second frame on; the first has no frame before it
    assert col['displacement_divergence'].tolist() == pytest.approx([0.0, 1.0, 1.0])
    short = dict(series, lateral_offset=series['lateral_offset'][:-1])
    with pytest.raises(ValueError, match='one value per control period'):
        frame_features(short, period, stride, 0.03, 0.02)
    with pytest.raises(ValueError, match='missing series g_hat'):
        frame_features({k: v for k, v in series.items() if k != 'g_hat'}, period, stride, 0.03, 0.02)
    with pytest.raises(ValueError, match='not a multiple'):
        frame_stride(0.03)


def test_first_order_response_is_the_zoh_lag():
    # a step from 0 to 1 at sample 1: y_k = 1 - exp(-(k - 1) T / tau) for k >= 1
    period, tau = 0.01, 0.03
    u = np.array([0.0] + [1.0] * 10)
    y = first_order_response(u, period, tau)
    k = np.arange(1, 11)
    assert y[0] == 0.0 and y[1] == 0.0
    assert y[2:] == pytest.approx(1.0 - np.exp(-(k[1:] - 1) * period / tau))
    # a rate limit of 2 rad/s caps each 10 ms step at 0.02
    limited = first_order_response(u, period, tau, rate_max=2.0)
    assert limited[2:6] == pytest.approx([0.02, 0.04, 0.06, 0.08])


def test_causal_mean_and_labels():
    assert causal_mean([1.0, 3.0, 5.0, 7.0], 2).tolist() == [1.0, 2.0, 4.0, 6.0]
    assert frame_labels([0.0, 0.05, 0.1], 0.05).tolist() == [False, True, True]
    assert frame_labels([0.0, 0.05], None).tolist() == [False, False]
