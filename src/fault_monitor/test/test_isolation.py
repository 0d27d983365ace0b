"""
Tests of the fault isolation (fault_monitor.isolation, docs/equations.md 3.7): the decision rule
on summed class probabilities, the online vote against the batch isolate_run, the plain-data
tree against scikit-learn's, and the model file carrying it.
"""
from __future__ import annotations

from fault_monitor.features import FEATURES
from fault_monitor.isolation import IsolationTree, IsolationVote, decide, isolate_run, split_label
from fault_monitor.tree_detector import TreeDetector, TreeParams
from fault_monitor.tree_model import ModelFileError, TreeModel
import numpy as np
import pytest

CLASSES = ('front_left/motor_dead', 'front_left/motor_loss', 'front_steer/steer_stuck',
           'body/dynamic_input')


def _frames(seed: int = 5, n: int = 400):
    """Synthetic frames: one feature column per class carries its fault (others noise)."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    for c, label in enumerate(CLASSES):
        rows = rng.normal(0.0, 0.3, (n, len(FEATURES)))
        rows[:, c] += 3.0
        X.append(rows)
        y += [label] * n
    return np.vstack(X), y


def test_decide_sums_per_actuator_then_picks_the_kind():
    # front_left has 0.3 + 0.3 = 0.6 > front_steer's 0.4 although the single largest class
    # is front_steer/steer_stuck: the actuator is decided first, then its kind
    iso = decide(CLASSES, [0.3, 0.3, 0.4, 0.0])
    assert (iso.actuator, iso.confidence) == ('front_left', pytest.approx(0.6))
    assert iso.kind in ('motor_dead', 'motor_loss')
    assert decide(CLASSES, [0.1, 0.5, 0.4, 0.0]).kind == 'motor_loss'
    assert split_label('rear_right/motor_dead') == ('rear_right', 'motor_dead')


def test_plain_tree_isolates_the_synthetic_faults():
    X, y = _frames()
    tree = IsolationTree.fit(X, y, FEATURES, max_depth=6, min_samples_leaf=5, frames=3)
    assert set(tree.classes) == set(CLASSES)
    # each fresh frame lands in its own class (the signal is 10 noise sigmas)
    Xt, yt = _frames(seed=6, n=50)
    pred = [tree.classes[int(np.argmax(d))] for d in tree.distributions(Xt)]
    assert np.mean([p == t for p, t in zip(pred, yt)]) > 0.99
    for d in tree.distributions(Xt):
        assert sum(d) == pytest.approx(1.0)


def test_vote_latches_after_its_frames_and_equals_isolate_run():
    X, y = _frames()
    tree = IsolationTree.fit(X, y, FEATURES, max_depth=6, min_samples_leaf=5, frames=3)
    rows = np.vstack((X[:2], X[800:805]))        # two healthy-ish motor frames, then steer
    vote = IsolationVote(tree)
    results = [vote.add(r) for r in rows[2:]]
    assert results[:2] == [None, None] and results[2] is not None
    assert results[2].actuator == 'front_steer' and results[2].kind == 'steer_stuck'
    assert results[-1] == results[2]                         # latched
    assert isolate_run(tree, rows, 2) == results[2]
    assert isolate_run(tree, rows, len(rows) - 2) is None    # the run ends first


def test_model_file_carries_the_isolation_tree(tmp_path):
    X, y = _frames()
    isolation = IsolationTree.fit(X, y, FEATURES, max_depth=4, min_samples_leaf=5)
    labels = np.array([label != 'body/dynamic_input' for label in y])
    detector = TreeDetector(TreeParams(max_depth=3, min_samples_leaf=5), FEATURES).fit(X, labels)
    model = TreeModel.from_sklearn(detector.tree, FEATURES, isolation=isolation)
    model.save(tmp_path / 'm.json')
    back = TreeModel.load(tmp_path / 'm.json')
    assert back == model and back.isolation == isolation
    # a model without an isolation tree is a detector only
    data = model.to_dict()
    data['isolation'] = None
    assert TreeModel.from_dict(data).isolation is None
    # a model file of format 1 (first-order actuator models) is refused: retrain
    data['format'] = 'ftc_tree_detector/1'
    with pytest.raises(ModelFileError, match='retrain'):
        TreeModel.from_dict(data)
