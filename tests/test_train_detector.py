"""``scripts/ftc train-detector`` (issue 14 item 1): a campaign directory gives the learned
detector's model file, deterministically, and that file decides every frame as the tree the
campaign scores; bad input is refused in one sentence."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ftc_tools.cli import main as cli

#: a small campaign (the golden one's draws): 16 runs of 6 s, 8 to train on
CAMPAIGN = ['campaign', '--runs', '16', '--seed', '11', '--duration', '6', '--workers', '2']


@pytest.fixture(scope='module')
def campaign_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp('train') / 'camp'
    assert cli([*CAMPAIGN, '--out', str(out)]) == 0
    return out


def test_the_model_file_is_deterministic_and_decides_as_the_campaigns_tree(campaign_dir, tmp_path, capsys):
    from fault_monitor.tree_model import TreeModel
    from ftc_tools.campaign import score
    from ftc_tools.campaign_report import load_campaign_dir

    a, b = tmp_path / 'a.json', tmp_path / 'sub' / 'b.json'
    assert cli(['train-detector', str(campaign_dir), '--out', str(a)]) == 0
    out = capsys.readouterr().out
    assert 'training runs' in out and 'isolation: tree of' in out
    assert cli(['train-detector', str(campaign_dir), '--out', str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
    model = TreeModel.load(a)
    config, specs, series, summary = load_campaign_dir(campaign_dir)
    scored = score(specs, series, config, int(summary['seed']))
    assert model.probability_threshold == pytest.approx(scored.thresholds['tree'], abs=0.0)
    assert model.training['seed'] == 11 and model.training['campaign'] == 'camp'
    from fault_monitor.features import DETECTION_FEATURES, FEATURES

    frames = np.concatenate([run['features'] for run in series.values()])
    # the detector reads its own columns of the frame row (the residual gains are left out)
    assert model.features == DETECTION_FEATURES
    columns = [FEATURES.index(f) for f in model.features]
    # the same leaf for every frame of the campaign: equal, not close
    assert model.probabilities(frames[:, columns]).tolist() == scored.tree.probability(frames).tolist()
    # and the isolation tree in the file is the campaign's, leaf for leaf
    assert model.isolation == scored.isolation_tree
    # another seed grows its tree with another random_state (here: the same splits or not,
    # but recorded)
    assert cli(['train-detector', str(campaign_dir), '--out', str(b), '--seed', '3']) == 0
    assert json.loads(b.read_text())['training']['seed'] == 3


def test_bad_input_is_one_sentence(campaign_dir, tmp_path, capsys):
    assert cli(['train-detector', str(tmp_path / 'missing'), '--out', str(tmp_path / 'm.json')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('scripts/ftc train-detector: ') and err.count('\n') == 1
    assert cli(['train-detector', str(campaign_dir), '--out', str(tmp_path)]) == 2
    assert 'is a directory' in capsys.readouterr().err
    (tmp_path / 'file').write_text('x')
    assert cli(['train-detector', str(campaign_dir), '--out', str(tmp_path / 'file' / 'm.json')]) == 2
    assert 'not a directory' in capsys.readouterr().err
