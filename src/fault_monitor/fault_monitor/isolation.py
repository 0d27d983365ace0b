"""
Fault isolation: which actuator failed and how (docs/equations.md 3.7 [proposed]; none of the
papers isolates), pure Python + numpy at run time (scikit-learn only to train).

A multi-class decision tree over the same frame features as the detector
(:data:`fault_monitor.features.FEATURES`: the per-wheel torque-residual means and the signed
steer-residual mean tell the actuator, the g_hat yaw mean an external yaw moment) gives each
frame a distribution over the classes ``<actuator>/<kind>`` (actuator: ``front_steer``,
``rear_steer``, a wheel of :data:`ftc_common.wheels.WHEELS` or ``body`` for an external
disturbance; kind: the FaultEvent kind). After the detector's alarm, :class:`IsolationVote`
sums the distributions of ``frames`` judged frames (the alarm frame and the following ones)
and then decides once, latched: the actuator with the largest summed probability, and its
kind with the largest share within it; ``confidence`` is that actuator's share of the sum.

The tree is plain data (:class:`IsolationTree`, stored in the detector's model file under
``isolation``) read by its own evaluator, comparing in float32 as scikit-learn does.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fault_monitor.tree_nodes import leaf, node_problem, sklearn_nodes

#: the actuator name of an external disturbance (a dynamic_input fault on the body)
EXTERNAL = 'body'
#: frames summed from the alarm frame on before the isolation is decided (at 20 Hz: 0.2 s
#: after the alarm)
DEFAULT_FRAMES = 5


def class_label(target: str, kind: str) -> str:
    """The isolation class of a fault: ``<actuator>/<kind>``."""
    return f'{target}/{kind}'


def split_label(label: str) -> tuple[str, str]:
    """(actuator, kind) of a class label."""
    actuator, _, kind = label.partition('/')
    return actuator, kind


@dataclass(frozen=True)
class IsolationTree:
    """A multi-class decision tree over frame features: ``fractions[node][c]`` is the
    weighted share of class ``classes[c]`` among the training frames of the node."""

    features: tuple[str, ...]
    classes: tuple[str, ...]
    left: tuple[int, ...]
    right: tuple[int, ...]
    feature: tuple[int, ...]
    threshold: tuple[float, ...]
    fractions: tuple[tuple[float, ...], ...]
    frames: int = DEFAULT_FRAMES

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError('an isolation tree needs classes')
        problem = node_problem(self.left, self.right, self.feature, self.threshold,
                               len(self.features))
        if problem:
            raise ValueError(f'isolation: {problem}')
        if len(self.fractions) != len(self.left):
            raise ValueError(f'isolation fractions has {len(self.fractions)} entries, left has '
                             f'{len(self.left)}')
        for i, f in enumerate(self.fractions):
            if len(f) != len(self.classes):
                raise ValueError(f'isolation node {i}: {len(f)} fractions for '
                                 f'{len(self.classes)} classes')
        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or self.frames < 1:
            raise ValueError(f'isolation frames must be an integer >= 1, got {self.frames!r}')

    def distribution(self, row: Sequence[float]) -> tuple[float, ...]:
        """The class shares of one frame's leaf (feature values in :attr:`features` order)."""
        return self.fractions[leaf(self.left, self.right, self.feature, self.threshold, row)]

    def distributions(self, rows: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(rows, dtype=float)
        return np.array([self.distribution(r) for r in x]).reshape(len(x), len(self.classes))

    def to_dict(self) -> dict[str, Any]:
        return {'features': list(self.features), 'classes': list(self.classes),
                'left': list(self.left), 'right': list(self.right),
                'feature': list(self.feature), 'threshold': list(self.threshold),
                'fractions': [list(f) for f in self.fractions], 'frames': self.frames}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'IsolationTree':
        keys = ('features', 'classes', 'left', 'right', 'feature', 'threshold', 'fractions',
                'frames')
        missing = [k for k in keys if k not in data]
        unknown = sorted(set(data) - set(keys))
        if missing or unknown:
            raise ValueError(f'isolation: missing keys {missing}, unknown keys {unknown}')
        for key in ('left', 'right', 'feature'):
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in data[key]):
                raise ValueError(f'isolation {key} must hold integers')
        return cls(features=tuple(str(f) for f in data['features']),
                   classes=tuple(str(c) for c in data['classes']),
                   left=tuple(data['left']), right=tuple(data['right']),
                   feature=tuple(data['feature']),
                   threshold=tuple(float(v) for v in data['threshold']),
                   fractions=tuple(tuple(float(v) for v in f) for f in data['fractions']),
                   frames=data['frames'])

    @classmethod
    def fit(cls, features: ArrayLike, labels: Sequence[str], feature_names: Sequence[str],
            max_depth: int = 10, min_samples_leaf: int = 20, random_state: int = 0,
            frames: int = DEFAULT_FRAMES) -> 'IsolationTree':
        """Grow the tree on faulty frames (one class label each), classes weighted equally."""
        from sklearn.tree import DecisionTreeClassifier

        X = np.asarray(features, dtype=float)
        y = np.asarray(labels)
        if X.ndim != 2 or X.shape[0] != y.size or y.size == 0:
            raise ValueError(f'isolation: features {X.shape} and labels {y.shape} do not match')
        classes, counts = np.unique(y, return_counts=True)
        weight = {c: y.size / (len(classes) * n) for c, n in zip(classes, counts)}
        tree = DecisionTreeClassifier(criterion='gini', max_depth=max_depth,
                                      min_samples_leaf=min_samples_leaf, random_state=random_state)
        tree.fit(X, y, sample_weight=np.array([weight[c] for c in y]))
        left, right, feature, threshold, fractions = sklearn_nodes(tree)
        return cls(features=tuple(feature_names), classes=tuple(str(c) for c in tree.classes_),
                   left=left, right=right, feature=feature, threshold=threshold,
                   fractions=tuple(tuple(float(v) for v in row) for row in fractions),
                   frames=frames)


@dataclass(frozen=True)
class Isolation:
    """A decided isolation: the failed ``actuator``, the fault ``kind``, ``confidence``
    (the actuator's share of the summed probability, 0..1)."""

    actuator: str
    kind: str
    confidence: float


def decide(classes: Sequence[str], total: Sequence[float]) -> Isolation:
    """The isolation of summed class probabilities (module docstring's rule; ties: the
    first in ``classes`` order)."""
    per_actuator: dict[str, float] = {}
    for label, p in zip(classes, total):
        actuator, _ = split_label(label)
        per_actuator[actuator] = per_actuator.get(actuator, 0.0) + float(p)
    actuator = max(per_actuator, key=lambda a: per_actuator[a])
    kinds = [(float(p), split_label(label)[1]) for label, p in zip(classes, total)
             if split_label(label)[0] == actuator]
    kind = max(kinds, key=lambda pk: pk[0])[1]
    mass = sum(per_actuator.values())
    return Isolation(actuator, kind, per_actuator[actuator] / mass if mass > 0 else 0.0)


class IsolationVote:
    """The online isolation after an alarm: :meth:`add` one judged frame's row at a time
    (from the alarm frame on); ``result`` is None until ``tree.frames`` frames are summed,
    then the latched :class:`Isolation`."""

    def __init__(self, tree: IsolationTree) -> None:
        self.tree = tree
        self.reset()

    def reset(self) -> None:
        self._total = [0.0] * len(self.tree.classes)
        self._count = 0
        self.result: Optional[Isolation] = None

    def add(self, row: Sequence[float]) -> Optional[Isolation]:
        if self.result is None:
            self._total = [a + b for a, b in zip(self._total, self.tree.distribution(row))]
            self._count += 1
            if self._count >= self.tree.frames:
                self.result = decide(self.tree.classes, self._total)
        return self.result


def isolate_run(tree: IsolationTree, rows: ArrayLike, alarm_frame: int) -> Optional[Isolation]:
    """What :class:`IsolationVote` decides on a run whose alarm tripped on frame
    ``alarm_frame`` of its feature matrix (None: the run ended first)."""
    x = np.asarray(rows, dtype=float)
    if alarm_frame + tree.frames > x.shape[0]:
        return None
    total = [0.0] * len(tree.classes)
    for r in x[alarm_frame:alarm_frame + tree.frames]:
        total = [a + b for a, b in zip(total, tree.distribution(r))]
    return decide(tree.classes, total)


__all__ = ['DEFAULT_FRAMES', 'EXTERNAL', 'Isolation', 'IsolationTree', 'IsolationVote',
           'class_label', 'decide', 'isolate_run', 'split_label']
