"""
``scripts/ftc train-detector CAMPAIGN_DIR --out FILE``: the learned detector's model file from
a campaign directory (docs/equations.md 3.6).

The tree is the one ``scripts/ftc report`` scores: :func:`ftc_tools.campaign.train_tree` on
the armed frames of the campaign's 'train' runs (scikit-learn, its random_state from the
campaign seed or ``--seed``), its probability threshold calibrated on their healthy frames
(:func:`ftc_tools.campaign.resolve_thresholds`) unless the campaign file fixes it, and the
campaign's debounce and arming time, and with it the isolation tree
(:func:`ftc_tools.campaign.train_isolation`: which actuator failed and how, docs/equations.md
3.7). The same directory and seed give the same file byte for byte. The file is plain JSON (:mod:`fault_monitor.tree_model`): the node reads it without
scikit-learn.
"""
from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any, Optional

from fault_monitor.detection import FRAME_PERIOD_S
from fault_monitor.tree_model import TreeModel
from ftc_tools.campaign import (CampaignError, _training_frames, resolve_thresholds, train_isolation,
                               train_tree)


def _commit() -> str:
    """The git commit of the source tree (empty outside a checkout)."""
    try:
        out = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], capture_output=True,
                             text=True, cwd=Path(__file__).resolve().parent, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ''
    return out.stdout.strip() if out.returncode == 0 else ''


def train_model(campaign_dir: Path, seed: Optional[int] = None) -> TreeModel:
    """The detector model of a campaign directory (module docstring); CampaignError if the
    directory cannot train one."""
    from ftc_tools.campaign_report import load_campaign_dir

    config, specs, series, summary = load_campaign_dir(campaign_dir)
    seed = int(summary['seed']) if seed is None else int(seed)
    tree = train_tree(specs, series, config.tree, seed, config.arm_s)
    thresholds, notes = resolve_thresholds(specs, series, config, tree, config.residual,
                                           config.g_hat, config.tree_threshold)
    tree_notes = [n for n in notes if n.startswith('tree')]
    if tree_notes:
        raise CampaignError('; '.join(tree_notes))
    isolation = train_isolation(specs, series, seed, config.arm_s)
    train = [s for s in specs if s.split == 'train' and s.index in series]
    # the frames the tree learned from (healthy before the onset, faulty from observability)
    frames = sum(int(_training_frames(s, series[s.index], config.arm_s)[0].sum()) for s in train)
    configurations = sorted({s.configuration for s in train})
    training: dict[str, Any] = {
        'campaign': Path(campaign_dir).resolve().name, 'campaign_file': config.source,
        'seed': seed, 'runs': len(specs), 'train_runs': len(train),
        'train_faulty_runs': sum(1 for s in train if s.fault is not None),
        'train_frames': frames, 'configurations': configurations,
        'max_depth': config.tree.max_depth, 'min_samples_leaf': config.tree.min_samples_leaf,
        'commit': _commit()}
    return TreeModel.from_sklearn(tree.tree, tree.used_features,
                                  probability_threshold=float(thresholds['tree']),
                                  debounce_frames=int(config.tree_threshold.debounce),
                                  arm_s=float(config.arm_s), frame_period_s=FRAME_PERIOD_S,
                                  training=training, isolation=isolation)


def main(campaign_dir: Path, out: Path, seed: Optional[int] = None) -> TreeModel:
    model = train_model(campaign_dir, seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    return model


__all__ = ['main', 'train_model']
