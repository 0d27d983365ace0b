"""
A trained decision-tree detector as plain data, and its evaluator (pure Python + numpy; no
scikit-learn, no pickle at run time), docs/equations.md 3.6.

``scripts/ftc train-detector CAMPAIGN_DIR --out FILE`` grows the tree of
:class:`fault_monitor.tree_detector.TreeDetector` on a campaign's training runs and writes it
with :meth:`TreeModel.save`; the online detector (:mod:`fault_monitor.learned_monitor`)
reads it with :meth:`TreeModel.load`, so a system-ROS install without scikit-learn runs the
same file. The file is JSON (floats written as Python's shortest round-trip repr, so reading it
back gives the trained thresholds bit for bit):

=====================  ==========================================================
key                    value
=====================  ==========================================================
format                 ``ftc_tree_detector/2`` (``/1`` files, trained on the features
                       of first-order actuator models, are refused: retrain)
features               the feature names, in the column order of the thresholds
                       (:data:`fault_monitor.features.FEATURES`)
left, right            child node of each node (-1: the node is a leaf)
feature                feature index tested at each node (-1 at leaves)
threshold              split value of each node: go left when x <= threshold
p_faulty               weighted fraction of faulty training frames in each node
probability_threshold  a frame is faulty when P(faulty) > this (calibrated on the
                       healthy training frames)
debounce_frames        faulty frames in a row that trip the (latched) alarm
arm_s                  [s] no frame before this time is judged
frame_period_s         [s] frame period (seed 002's 20 Hz)
training               where the tree comes from: campaign directory name, seed, runs,
                       configuration(s), frames, git commit
isolation              the isolation tree (null: none),
                       :class:`fault_monitor.isolation.IsolationTree`: features,
                       classes, left, right, feature, threshold, fractions (per
                       node, per class), frames (summed after the alarm)
=====================  ==========================================================

scikit-learn compares a feature cast to float32 with a float64 threshold (its trees store X as
float32); :meth:`TreeModel.probability` does the same, so it decides every frame as the
trained tree does (tested against ``predict_proba``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fault_monitor.isolation import IsolationTree
from fault_monitor.tree_nodes import leaf, node_problem, sklearn_nodes

FORMAT = 'ftc_tree_detector/2'
#: the earlier format: its residual features were measured against first-order actuator
#: models, so its thresholds mean something else now (refused: retrain)
OLD_FORMATS = ('ftc_tree_detector/1',)
_KEYS = ('format', 'features', 'left', 'right', 'feature', 'threshold', 'p_faulty',
         'probability_threshold', 'debounce_frames', 'arm_s', 'frame_period_s', 'training')
_OPTIONAL_KEYS = ('isolation',)


class ModelFileError(ValueError):
    """A detector model file that cannot be used (the message names the file and the key)."""


@dataclass(frozen=True)
class TreeModel:
    """A binary decision tree over frame features (module docstring for the fields)."""

    features: tuple[str, ...]
    left: tuple[int, ...]
    right: tuple[int, ...]
    feature: tuple[int, ...]
    threshold: tuple[float, ...]
    p_faulty: tuple[float, ...]
    probability_threshold: float = 0.5
    debounce_frames: int = 2
    arm_s: float = 1.0
    frame_period_s: float = 0.05
    training: Mapping[str, Any] = field(default_factory=dict)
    isolation: Optional[IsolationTree] = None

    def __post_init__(self) -> None:
        problem = node_problem(self.left, self.right, self.feature, self.threshold,
                               len(self.features))
        if problem:
            raise ValueError(problem)
        if len(self.p_faulty) != len(self.left):
            raise ValueError(f'p_faulty has {len(self.p_faulty)} entries, left has {len(self.left)}')
        for i, p in enumerate(self.p_faulty):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f'node {i}: p_faulty {p} outside [0, 1]')
        if not 0.0 <= self.probability_threshold <= 1.0:
            raise ValueError(f'probability_threshold {self.probability_threshold} outside [0, 1]')
        if isinstance(self.debounce_frames, bool) or not isinstance(self.debounce_frames, int) \
                or self.debounce_frames < 1:
            raise ValueError(f'debounce_frames must be an integer >= 1, got {self.debounce_frames!r}')
        if not (math.isfinite(self.arm_s) and self.arm_s >= 0.0):
            raise ValueError(f'arm_s must be >= 0, got {self.arm_s}')
        if not (math.isfinite(self.frame_period_s) and self.frame_period_s > 0.0):
            raise ValueError(f'frame_period_s must be > 0, got {self.frame_period_s}')

    @property
    def depth(self) -> int:
        """Edges on the longest root-to-leaf path."""
        depth = [0] * len(self.left)
        for i, (a, b) in enumerate(zip(self.left, self.right)):
            if a != -1:
                depth[a] = depth[b] = depth[i] + 1
        return max(depth)

    def probability(self, row: Sequence[float]) -> float:
        """P(faulty) of one frame (feature values in :attr:`features` order)."""
        # float32 as scikit-learn's trees compare (module docstring)
        return self.p_faulty[leaf(self.left, self.right, self.feature, self.threshold, row)]

    def probabilities(self, rows: ArrayLike) -> NDArray[np.float64]:
        """:meth:`probability` of each row of a (frames, features) matrix."""
        x = np.asarray(rows, dtype=float)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise ValueError(f'rows need shape (frames, {len(self.features)}), got {x.shape}')
        return np.array([self.probability(r) for r in x])

    # --- files -----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {'format': FORMAT, 'features': list(self.features), 'left': list(self.left),
                'right': list(self.right), 'feature': list(self.feature),
                'threshold': list(self.threshold), 'p_faulty': list(self.p_faulty),
                'probability_threshold': self.probability_threshold,
                'debounce_frames': self.debounce_frames, 'arm_s': self.arm_s,
                'frame_period_s': self.frame_period_s, 'training': dict(self.training),
                'isolation': None if self.isolation is None else self.isolation.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = 'model') -> 'TreeModel':
        """The model of a :meth:`to_dict` mapping; ModelFileError naming ``where`` and the key."""
        if not isinstance(data, Mapping):
            raise ModelFileError(f'{where}: expected a JSON object, got {type(data).__name__}')
        if data.get('format') in OLD_FORMATS:
            raise ModelFileError(f"{where}: format {data.get('format')!r} was trained on features "
                                 'that this version computes differently; retrain it with '
                                 'scripts/ftc train-detector')
        if data.get('format') != FORMAT:
            raise ModelFileError(f"{where}: format {data.get('format')!r} is not {FORMAT!r}")
        missing = [k for k in _KEYS if k not in data]
        unknown = sorted(set(data) - set(_KEYS) - set(_OPTIONAL_KEYS))
        if missing or unknown:
            raise ModelFileError(f'{where}: missing keys {missing}, unknown keys {unknown}'
                                 f' (allowed: {", ".join(_KEYS)})')
        try:
            def ints(key: str) -> tuple[int, ...]:
                values = data[key]
                if not all(isinstance(v, int) and not isinstance(v, bool) for v in values):
                    raise ValueError(f'{key} must hold integers')
                return tuple(values)

            def floats(key: str) -> tuple[float, ...]:
                return tuple(float(v) for v in data[key])

            features = tuple(str(f) for f in data['features'])
            isolation = data.get('isolation')
            return cls(features=features, left=ints('left'),
                       right=ints('right'), feature=ints('feature'),
                       threshold=floats('threshold'), p_faulty=floats('p_faulty'),
                       probability_threshold=float(data['probability_threshold']),
                       debounce_frames=data['debounce_frames'], arm_s=float(data['arm_s']),
                       frame_period_s=float(data['frame_period_s']),
                       training=dict(data['training'] or {}),
                       isolation=None if isolation is None else IsolationTree.from_dict(isolation))
        except (TypeError, ValueError, AttributeError) as err:
            raise ModelFileError(f'{where}: {err}') from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + '\n')

    @classmethod
    def load(cls, path: str | Path) -> 'TreeModel':
        """The model in ``path``; ModelFileError (one sentence) if it is missing or malformed."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as err:
            raise ModelFileError(f'{p}: cannot read the detector model ({err.strerror})') from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ModelFileError(f'{p}: not JSON ({err.msg} at line {err.lineno})') from None
        return cls.from_dict(data, str(p))

    @classmethod
    def from_sklearn(cls, tree: Any, features: Sequence[str], **kwargs: Any) -> 'TreeModel':
        """The plain-data form of a fitted ``sklearn.tree.DecisionTreeClassifier`` with
        boolean classes (P(faulty) = the weighted fraction of class True in each node)."""
        left, right, feature, threshold, fractions = sklearn_nodes(tree)
        classes = list(tree.classes_)
        p = fractions[:, classes.index(True)] if True in classes else np.zeros(len(left))
        return cls(features=tuple(features), left=left, right=right, feature=feature,
                   threshold=threshold, p_faulty=tuple(float(v) for v in p), **kwargs)


__all__ = ['FORMAT', 'ModelFileError', 'TreeModel']
