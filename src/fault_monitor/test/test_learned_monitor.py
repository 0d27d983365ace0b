"""
Tests of the learned detector's pieces (docs/equations.md 3.6): the plain-data tree against the
scikit-learn tree it was exported from, the model file, the online features against the batch
frame features, and the debounced, armed, latched alarm against the campaigns' rule.
"""
from __future__ import annotations

import json
import math

from fault_monitor.detection import first_alarm_index
from fault_monitor.features import FEATURES, OnlineFeatures, frame_features, frame_stride
from fault_monitor.learned_monitor import LearnedMonitor
from fault_monitor.tree_detector import TreeDetector, TreeParams
from fault_monitor.tree_model import FORMAT, ModelFileError, TreeModel
from ftc_common.vehicle import vehicle_params
import numpy as np
import pytest

VEHICLE = vehicle_params('chen2019')


def _fitted(seed: int = 3) -> tuple[TreeDetector, np.ndarray]:
    """A tree on synthetic frames: faulty when feature 2 (g_hat_norm) or 10 (torque) is large."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(3000, len(FEATURES))) * np.linspace(0.1, 3.0, len(FEATURES))
    y = (X[:, 2] > 0.4) | (X[:, 10] > 2.5) | (rng.random(3000) < 0.03)
    return TreeDetector(TreeParams(max_depth=6, min_samples_leaf=20), FEATURES).fit(X, y), X


def _model(**kwargs) -> TreeModel:
    tree, _ = _fitted()
    return TreeModel.from_sklearn(tree.tree, FEATURES, **kwargs)


def test_plain_tree_decides_every_frame_as_the_sklearn_tree():
    tree, X = _fitted()
    model = TreeModel.from_sklearn(tree.tree, FEATURES)
    rng = np.random.default_rng(9)
    # fresh frames, and frames placed exactly on the split values (the float32 comparison)
    on_split = np.tile(X[:len(model.left)], 1)
    for i, (f, th) in enumerate(zip(model.feature, model.threshold)):
        if f >= 0:
            on_split[i, f] = th
    rows = np.vstack((rng.normal(size=(2000, len(FEATURES))) * 2.0, X[:500], on_split))
    # equal, not close: the same comparisons on the same numbers select the same leaf
    assert model.probabilities(rows).tolist() == tree.probability(rows).tolist()
    assert model.depth <= 6


def test_model_file_round_trip_is_exact(tmp_path):
    model = _model(probability_threshold=0.73, debounce_frames=3, arm_s=1.0,
                   training={'campaign': 'x', 'seed': 5})
    path = tmp_path / 'm.json'
    model.save(path)
    assert TreeModel.load(path) == model
    data = json.loads(path.read_text())
    assert data['format'] == FORMAT and data['features'] == list(FEATURES)


@pytest.mark.parametrize('change, message', [
    (lambda d: d.update(format='other/1'), 'format'),
    (lambda d: d.pop('threshold'), 'missing keys'),
    (lambda d: d.update(extra=1), 'unknown keys'),
    (lambda d: d['left'].__setitem__(0, 0), 'out of range'),
    (lambda d: d['p_faulty'].__setitem__(0, 1.5), 'outside'),
    (lambda d: d.update(debounce_frames=0), 'debounce_frames'),
    (lambda d: d['left'].__setitem__(0, 'a'), 'integers'),
])
def test_bad_model_files_are_refused_naming_the_file(tmp_path, change, message):
    data = _model().to_dict()
    change(data)
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match=message) as err:
        TreeModel.load(path)
    assert str(path) in str(err.value)
    with pytest.raises(ModelFileError, match='cannot read'):
        TreeModel.load(tmp_path / 'missing.json')
    (tmp_path / 'text.json').write_text('not json')
    with pytest.raises(ModelFileError, match='not JSON'):
        TreeModel.load(tmp_path / 'text.json')


def _series(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    return {'lateral_offset': rng.normal(0, 0.1, n), 'heading_error': rng.normal(0, 0.02, n),
            'g_hat': rng.normal(0, 1.0, (n, 4)), 'yaw_rate': rng.normal(0.2, 0.05, n),
            'speed': 20.0 + rng.normal(0, 0.1, n), 'curvature': rng.normal(0.01, 0.001, n),
            'output_error': rng.normal(0, 0.05, (n, 3)),
            'position': np.column_stack((20.0 * t, rng.normal(0, 0.02, n))),
            'front_steer_measured': rng.normal(0.02, 0.01, n),
            'front_steer_command': rng.normal(0.02, 0.02, n),
            'wheel_torque_applied': rng.normal(100, 20, (n, 4)),
            'wheel_torque_command': rng.normal(100, 30, (n, 4))}


def test_online_features_are_the_batch_frames():
    period, n = 0.01, 503
    series = _series(n)
    stride = frame_stride(period)
    batch = frame_features(series, period, stride, VEHICLE)
    online = OnlineFeatures(period, stride, VEHICLE)
    rows = [online.update(*(series[k][i] for k in series)) for i in range(n)]
    frames = [r for r in rows if r is not None]
    assert [i for i, r in enumerate(rows) if r is not None] == list(range(0, n, stride))
    assert np.array(frames).tolist() == batch.tolist()
    online.reset()
    assert online.update(*(series[k][0] for k in series)) == tuple(batch[0])


def test_learned_monitor_alarm_is_the_campaign_rule():
    """The online alarm trips on the frame where the campaigns' rule (armed frames, P > the
    threshold, debounce in a row, first_alarm_index) puts it."""
    model = _model(probability_threshold=0.6, debounce_frames=2, arm_s=1.0)
    period, n = 0.01, 800
    series = _series(n, seed=4)
    # healthy: g_hat_norm ~0.1 and torque residuals ~1 N m, below the synthetic tree's
    # splits (0.4, 2.5); a fault from 4.5 s makes g_hat_norm ~4
    series['g_hat'] *= 0.05
    series['wheel_torque_command'][:] = 100.0
    series['wheel_torque_applied'] = 100.0 + 0.02 * series['wheel_torque_applied'] - 2.0
    series['g_hat'][450:] += 2.0
    stride = frame_stride(period)
    frames = frame_features(series, period, stride, VEHICLE)
    frame_t = np.arange(0, n, stride) * period
    flags = model.probabilities(frames) > 0.6
    flags[frame_t < 1.0 - 1e-9] = False
    j = first_alarm_index(flags.astype(float), 0.5, 2)
    assert j is not None and frame_t[j] >= 4.5 - 1e-9
    monitor = LearnedMonitor(model, period, VEHICLE)
    outs = [monitor.step(k * period, *(series[key][k] for key in series)) for k in range(n)]
    assert outs[-1].alarm and outs[-1].alarm_time == pytest.approx(frame_t[j], abs=1e-12)
    first = next(k for k, o in enumerate(outs) if o.alarm)
    assert first == j * stride and all(o.alarm for o in outs[first:])      # latched
    assert not any(o.judged for o in outs[:100])                          # armed at 1 s
    assert all(o.mode == 1 for o in outs[first:]) and outs[0].mode == 0


def test_learned_monitor_arming_override():
    model = _model(probability_threshold=0.0, debounce_frames=1, arm_s=1.0)
    # P > 0 on a leaf with any faulty training frame: a constant faulty input alarms at the
    # first judged frame, which the arming time sets
    row = {k: v[:1].repeat(300, axis=0) for k, v in _series(1).items()}
    row['g_hat'][:] = 5.0
    for arm, expected in ((None, 1.0), (0.0, 0.0), (2.0, 2.0)):
        monitor = LearnedMonitor(model, 0.01, VEHICLE, arm_s=arm)
        for k in range(300):
            out = monitor.step(k * 0.01, *(row[key][k] for key in row))
        assert math.isclose(out.alarm_time, expected, abs_tol=1e-12), arm
