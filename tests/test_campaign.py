"""
Fault-detection campaigns (issue 6): reproducible from the seed whatever the worker count,
files that read back, the report, Ctrl-C keeping the finished runs, and bad input refused in
one sentence. Runs are cut at 6 s (onsets then fall in [3, 4] s) to keep the suite fast;
no ROS is involved (the headless runner), only scripts/ftc's process for the CLI cases.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import time

from ftc_tools import campaign
from ftc_tools.campaign_report import read_specs, write_report
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RUNS, DURATION = 8, 6.0


def _rows(path: Path) -> list[dict]:
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def _deterministic(summary: dict) -> dict:
    """summary.json without what depends on the wall clock (run time, detector compute time)."""
    out = {k: v for k, v in summary.items() if k not in (
        'wall_time_s', 'runs_per_s', 'simulated_s_per_wall_s', 'workers', 'table')}
    out['detectors'] = {name: {k: v for k, v in d.items() if not k.startswith('fd_time')}
                        for name, d in summary['detectors'].items()}
    return out


@pytest.fixture(scope='module')
def two_campaigns(tmp_path_factory):
    """The same seed run with 1 worker and with 2 workers."""
    base = tmp_path_factory.mktemp('campaign')
    out = {}
    for workers in (1, 2):
        d = base / f'w{workers}'
        campaign.run_campaign(d, RUNS, workers=workers, seed=5, duration_s=DURATION, progress=False)
        out[workers] = d
    return out


def test_campaign_is_reproducible_from_its_seed(two_campaigns):
    one, two = two_campaigns[1], two_campaigns[2]
    assert _rows(one / 'runs.csv') == _rows(two / 'runs.csv')
    s1 = json.loads((one / 'summary.json').read_text())
    s2 = json.loads((two / 'summary.json').read_text())
    assert _deterministic(s1) == _deterministic(s2)
    with np.load(one / 'series.npz') as a, np.load(two / 'series.npz') as b:
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])   # bit-identical runs


def test_campaign_draws_depend_on_seed_and_index_only():
    config = campaign.load_campaign()
    a = campaign.draw_runs(config, 30, seed=9)
    b = campaign.draw_runs(config, 12, seed=9)
    assert a[:12] == b                       # more runs do not change the first ones
    assert campaign.draw_runs(config, 12, seed=10) != b
    kinds = {s.fault.kind for s in a if s.fault}
    assert len(kinds) >= 5                   # the draws cover the fault table
    assert any(s.fault is None for s in a)   # and fault-free runs
    for s in a:
        if s.fault is not None:              # onset leaves min_fault_s of fault before the end
            lo, hi = config.onset_s
            assert lo <= s.fault.onset_s <= min(hi, s.duration_s - config.min_fault_s) + 1e-9


def test_campaign_files_agree(two_campaigns):
    d = two_campaigns[2]
    rows = _rows(d / 'runs.csv')
    assert len(rows) == RUNS
    summary = json.loads((d / 'summary.json').read_text())
    assert summary['runs_completed'] == RUNS and summary['complete']
    test_rows = [r for r in rows if r['split'] == 'test']
    assert summary['held_out_runs'] == len(test_rows)
    # the summary's detection rate is the runs.csv rows' (held-out, faulty, alarm after onset)
    for name, det in summary['detectors'].items():
        faulty = [r for r in test_rows if r['fault_kind'] != 'none']
        detected = [r for r in faulty if r[f'{name}_delay_s'] != '']
        if faulty:
            assert det['detection_rate_pct'] == pytest.approx(100.0 * len(detected) / len(faulty))
        frames = sum(int(r[f'{name}_faulty_frames']) for r in test_rows)
        hits = sum(int(r[f'{name}_detected_frames']) for r in test_rows)
        if frames:
            assert det['fd_rate_pct'] == pytest.approx(100.0 * hits / frames)
    specs = read_specs(d / 'runs.csv')
    assert specs == campaign.draw_runs(campaign.load_campaign(d / 'campaign.yaml'), RUNS, 5, DURATION)


def test_report_writes_tables_and_plots(two_campaigns, tmp_path):
    paths = write_report(two_campaigns[1], tmp_path / 'report')
    text = paths[0].read_text()
    assert '| residual |' in text and '| g_hat |' in text and 'Threshold sweeps' in text
    for name in ('delay_distribution.png', 'detection_by_kind.png', 'threshold_sweep.png'):
        png = tmp_path / 'report' / name
        assert png.stat().st_size > 5000 and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    sweeps = json.loads((tmp_path / 'report' / 'sweeps.json').read_text())
    # raising a threshold can only delay or remove alarms: the runs with an alarm (detected
    # faulty runs + false-alarm runs, disjoint) never increase along the sweep
    for name in ('residual', 'g_hat', 'tree'):
        alarmed = [round(r['detection_rate_pct'] * r['faulty_runs'] / 100
                         + r['false_alarm_rate_pct'] * r['runs'] / 100) for r in sweeps[name]]
        assert all(a >= b for a, b in zip(alarmed, alarmed[1:])), (name, alarmed)


@pytest.mark.parametrize('text, message', [
    ('faults: {}\nconfiguration: passive_ftc\nscenarios: [steady_state_circle]\n', 'lists no fault kind'),
    ('configuration: passive_ftc\nscenarios: [steady_state_circle]\nfaults:\n  melt: {targets: [body]}\n',
     'unknown key(s) melt'),
    ('configuration: passive_ftc\nscenarios: [steady_state_circle]\nfaults:\n'
     '  motor_loss: {targets: [front_left], magnitude: [0.5, 2.0]}\n', 'not a number in [0, 1]'),
    ('configuration: warp\nscenarios: [steady_state_circle]\nfaults: {}\n', 'configuration'),
    ('configuration: passive_ftc\nscenarios: [nowhere]\nfaults: {}\n', 'no shipped scenario'),
    ('configuration: passive_ftc\nscenarios: [steady_state_circle]\nfaults:\n'
     '  steer_stuck: {targets: [front_steer]}\ndetectors:\n  g_hat: {threshold: often}\n',
     "neither a number nor 'calibrate'"),
    (': : :\n', 'not valid YAML'),
])
def test_bad_campaign_file_is_one_sentence(tmp_path, text, message):
    path = tmp_path / 'c.yaml'
    path.write_text(text)
    with pytest.raises(campaign.CampaignError) as err:
        campaign.load_campaign(path)
    assert message in str(err.value)
    assert '\n' not in str(err.value)


def _ftc(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.Popen([str(ROOT / 'scripts' / 'ftc'), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def test_cli_bad_input(tmp_path):
    for args, message in ((['campaign', '--runs', '0'], '--runs must be an integer >= 1'),
                          (['campaign', '--campaign', str(tmp_path / 'none.yaml')], 'no such campaign file'),
                          (['report', str(tmp_path)], 'not a campaign directory')):
        proc = _ftc(*args, '--out', str(tmp_path / 'x')) if args[0] == 'campaign' else _ftc(*args)
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, err
        assert message in err and 'Traceback' not in err


def test_ctrl_c_keeps_the_finished_runs(tmp_path):
    # SIGINT once a few runs have finished: the CLI scores and writes those, exits 130
    out = tmp_path / 'c'
    proc = _ftc('campaign', '--runs', '200', '--workers', '2', '--seed', '3', '--duration', '5',
                '--out', str(out), start_new_session=True)
    deadline = time.monotonic() + 180
    lines = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        lines.append(line)
        if 'runs [' in line and not line.startswith('campaign: 0/') and '/200' in line \
                and int(line.split(':')[1].split('/')[0]) >= 4:
            break
        if not line and proc.poll() is not None:
            break
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, ''.join(lines) + stderr
    rows = _rows(out / 'runs.csv')
    summary = json.loads((out / 'summary.json').read_text())
    assert 4 <= len(rows) < 200 == summary['runs_requested']
    assert summary['runs_completed'] == len(rows) and not summary['complete']
    assert 'INTERRUPTED' in (out / 'summary.md').read_text()
