"""
The node arrays of a decision tree as plain data, shared by the detector's and the
isolation's trees (:mod:`fault_monitor.tree_model`, :mod:`fault_monitor.isolation`): their
check, the walk to a frame's leaf, and their export from a fitted scikit-learn tree.

A tree is four tuples over its nodes: ``left``, ``right`` (children, -1 at a leaf),
``feature`` (the column tested, -1 at a leaf) and ``threshold`` (go left when the frame's
value, cast to float32 as scikit-learn's trees compare, is <= it).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np


def node_problem(left: Sequence[int], right: Sequence[int], feature: Sequence[int],
                 threshold: Sequence[float], n_features: int) -> str | None:
    """Why the node arrays do not form a tree over ``n_features`` columns, else None."""
    n = len(left)
    if n == 0:
        return 'a tree needs at least one node'
    for name, values in (('right', right), ('feature', feature), ('threshold', threshold)):
        if len(values) != n:
            return f'{name} has {len(values)} entries, left has {n}'
    for i in range(n):
        a, b, f = left[i], right[i], feature[i]
        if (a == -1) != (b == -1):
            return f'node {i}: one child only'
        if a != -1 and not (i < a < n and i < b < n and 0 <= f < n_features):
            return (f'node {i}: children {a}, {b} or feature {f} out of range '
                    '(children come after their parent)')
        if a != -1 and not math.isfinite(threshold[i]):
            return f'node {i}: threshold {threshold[i]} is not finite'
    return None


def leaf(left: Sequence[int], right: Sequence[int], feature: Sequence[int],
         threshold: Sequence[float], row: Sequence[float]) -> int:
    """The leaf a frame's row (values in the tree's feature order) falls in."""
    node = 0
    while left[node] != -1:
        node = left[node] if float(np.float32(row[feature[node]])) <= threshold[node] \
            else right[node]
    return node


def sklearn_nodes(tree: Any) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...],
                                      tuple[float, ...], np.ndarray]:
    """(left, right, feature, threshold, class fractions per node) of a fitted
    ``sklearn.tree.DecisionTreeClassifier`` (columns of the fractions: ``tree.classes_``)."""
    t = tree.tree_
    value = np.asarray(t.value)[:, 0, :]
    # scikit-learn >= 1.4 stores the class fractions that predict_proba returns as they are
    # (renormalising would move their last bits); older releases stored weights
    sums = value.sum(axis=1, keepdims=True)
    fractions = value if np.allclose(sums, 1.0, rtol=0.0, atol=1e-9) else value / sums
    is_leaf = t.children_left == -1
    return (tuple(int(v) for v in t.children_left), tuple(int(v) for v in t.children_right),
            tuple(-1 if is_leaf[i] else int(f) for i, f in enumerate(t.feature)),
            tuple(0.0 if is_leaf[i] else float(v) for i, v in enumerate(t.threshold)), fractions)


__all__ = ['leaf', 'node_problem', 'sklearn_nodes']
