"""
Decision-tree fault detector in the spirit of seed 002's DFTL (docs/equations.md 3.3), pure
(numpy + scikit-learn).

Seed 002 grows a tree whose splits maximise the weighted information gain dIG (eq 11) with
the weighted Gini impurity (eq 12 [fix]) and sample weights W (eq 10), and scores it by the
weighted misclassification rate dr_t (eq 14). That is CART with ``criterion='gini'`` and
``sample_weight = W``, which scikit-learn's DecisionTreeClassifier implements (3.3
[proposed]). Frames come from :mod:`fault_monitor.features`; label 1 = fault active.

Choices of this reference (the paper leaves them open):

* W: class-balanced weights, w_i = n / (2 n_c) for a frame of class c (n_c frames of that
  class): healthy frames outnumber faulty ones before the onsets and in fault-free runs, and
  unweighted Gini would trade misses for false alarms;
* ``max_depth`` 6 and ``min_samples_leaf`` 40 frames (2 s of driving): deep enough for the
  interactions of a few residuals, coarse enough not to learn one run's noise;
* the detector latches like the residual monitor: an alarm on ``debounce_frames`` (2)
  consecutive frames classified faulty, i.e. 0.05-0.1 s of evidence at 20 Hz, then stays.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fault_monitor.detection import first_alarm_index


@dataclass(frozen=True)
class TreeParams:
    """Growth and decision parameters of :class:`TreeDetector` (module docstring)."""

    max_depth: int = 6
    min_samples_leaf: int = 40
    probability_threshold: float = 0.5     # P(faulty) of a leaf above which a frame is faulty
    debounce_frames: int = 2
    random_state: int = 0

    def __post_init__(self) -> None:
        for name in ('max_depth', 'min_samples_leaf', 'debounce_frames'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be an integer >= 1, got {value!r}')
        if not 0.0 < self.probability_threshold < 1.0:
            raise ValueError(f'probability_threshold must be in (0, 1), got {self.probability_threshold!r}')


def balanced_weights(labels: ArrayLike) -> NDArray[np.float64]:
    """W of eq 10 [proposed]: w_i = n / (2 n_c); both classes then weigh n/2 in total."""
    y = np.asarray(labels, dtype=bool)
    n, n1 = y.size, int(y.sum())
    n0 = n - n1
    w = np.empty(n)
    w[y] = n / (2.0 * n1) if n1 else 0.0
    w[~y] = n / (2.0 * n0) if n0 else 0.0
    return w


def gini(labels: ArrayLike, weights: ArrayLike) -> float:
    """Weighted Gini impurity IG(V) of eq 12 [fix]: 1 - sum_c (W(V_c) / W(V))^2."""
    y = np.asarray(labels, dtype=bool)
    w = np.asarray(weights, dtype=float)
    total = w.sum()
    if total <= 0.0:
        return 0.0
    p1 = w[y].sum() / total
    return 1.0 - p1 ** 2 - (1.0 - p1) ** 2


def information_gain(labels: ArrayLike, weights: ArrayLike, left: ArrayLike) -> float:
    """dIG of eq 11 with weight fractions (3.3 [fix]) for the split ``left`` (bool mask)."""
    y = np.asarray(labels, dtype=bool)
    w = np.asarray(weights, dtype=float)
    m = np.asarray(left, dtype=bool)
    total = w.sum()
    return (gini(y, w) - w[m].sum() / total * gini(y[m], w[m])
            - w[~m].sum() / total * gini(y[~m], w[~m]))


def diagnostic_rate(labels: ArrayLike, predicted: ArrayLike, weights: ArrayLike) -> float:
    """dr_t of eq 14: weighted misclassification rate sum_{y != y'} W / sum W."""
    y = np.asarray(labels, dtype=bool)
    p = np.asarray(predicted, dtype=bool)
    w = np.asarray(weights, dtype=float)
    return float(w[y != p].sum() / w.sum())


class TreeDetector:
    """A weighted-Gini decision tree over frame features, latched by a debounce."""

    def __init__(self, params: TreeParams = TreeParams(),
                 feature_names: Optional[Sequence[str]] = None,
                 use: Optional[Sequence[str]] = None) -> None:
        """``feature_names``: the columns of the frames given to :meth:`fit` and
        :meth:`probability`; ``use``: the names of the columns the tree reads (all by default)."""
        self.params = params
        self.feature_names = list(feature_names) if feature_names is not None else None
        if use is not None and self.feature_names is None:
            raise ValueError('use needs feature_names')
        self._columns = None if use is None else [self.feature_names.index(u) for u in use]
        self._tree = None

    @property
    def used_features(self) -> Optional[list[str]]:
        """The names of the columns the tree reads, in its own column order."""
        if self._columns is None:
            return self.feature_names
        return [self.feature_names[c] for c in self._columns]

    def _select(self, X: np.ndarray) -> np.ndarray:
        return X if self._columns is None else X[:, self._columns]

    def fit(self, features: ArrayLike, labels: ArrayLike,
            weights: Optional[ArrayLike] = None) -> 'TreeDetector':
        """Grow the tree on training frames (weights: :func:`balanced_weights` by default)."""
        from sklearn.tree import DecisionTreeClassifier

        X = np.asarray(features, dtype=float)
        y = np.asarray(labels, dtype=bool)
        if X.ndim != 2 or X.shape[0] != y.size:
            raise ValueError(f'features {X.shape} and labels {y.shape} do not match')
        if y.all() or not y.any():
            raise ValueError('the training frames need both classes (faulty and healthy)')
        if not np.all(np.isfinite(X)):
            raise ValueError('the training features contain NaN or inf')
        w = balanced_weights(y) if weights is None else np.asarray(weights, dtype=float)
        X = self._select(X)
        p = self.params
        self._tree = DecisionTreeClassifier(criterion='gini', max_depth=p.max_depth,
                                            min_samples_leaf=p.min_samples_leaf,
                                            random_state=p.random_state)
        self._tree.fit(X, y, sample_weight=w)
        return self

    @property
    def tree(self):
        """The fitted sklearn DecisionTreeClassifier."""
        if self._tree is None:
            raise RuntimeError('TreeDetector: fit() first')
        return self._tree

    def probability(self, features: ArrayLike) -> NDArray[np.float64]:
        """P(faulty) of each frame (the weighted class fraction of its leaf)."""
        tree = self.tree
        proba = tree.predict_proba(self._select(np.asarray(features, dtype=float)))
        if proba.shape[1] == 1:     # a tree that saw a single class (fit() refuses it)
            return np.full(proba.shape[0], float(tree.classes_[0]))
        return proba[:, list(tree.classes_).index(True)]

    def classify(self, features: ArrayLike, threshold: Optional[float] = None) -> NDArray[np.bool_]:
        """Raw per-frame decision: P(faulty) > threshold (default the params')."""
        th = self.params.probability_threshold if threshold is None else threshold
        return self.probability(features) > th

    def alarm_index(self, flags: ArrayLike) -> Optional[int]:
        """First frame of the latched alarm from raw flags (``debounce_frames`` in a row)."""
        return first_alarm_index(np.asarray(flags, dtype=float), 0.5, self.params.debounce_frames)

    def importances(self) -> dict[str, float]:
        """Weighted-Gini importance of each feature (sums to 1)."""
        names = self.used_features or [f'x{i}' for i in range(self.tree.n_features_in_)]
        return {name: float(v) for name, v in zip(names, self.tree.feature_importances_)}

    def describe(self) -> str:
        """The tree as text (sklearn.tree.export_text)."""
        from sklearn.tree import export_text

        return export_text(self.tree, feature_names=self.used_features, decimals=4)


__all__ = ['TreeDetector', 'TreeParams', 'balanced_weights', 'diagnostic_rate', 'gini',
           'information_gain']
