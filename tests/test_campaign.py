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


def test_a_dask_cluster_gives_the_local_campaign_bit_for_bit(two_campaigns, tmp_path):
    """Issue 13 item 2: the same seed on a Dask cluster of 2 worker processes started here
    (--backend dask --address) writes the local campaign's rows, summary and series exactly:
    each run depends on its spec alone. The extra is installed on first use (the project's
    venv), as scripts/ftc campaign --backend dask does."""
    import logging

    from ftc_tools.dask_backend import ensure_installed
    ensure_installed()
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        d = tmp_path / 'dask'
        summary = campaign.run_campaign(d, RUNS, workers=2, seed=5, duration_s=DURATION,
                                        progress=False, backend='dask',
                                        address=cluster.scheduler_address)
    local = two_campaigns[2]
    assert summary['runs_completed'] == RUNS and not summary['interrupted']
    assert _rows(d / 'runs.csv') == _rows(local / 'runs.csv')
    assert _deterministic(json.loads((d / 'summary.json').read_text())) == \
        _deterministic(json.loads((local / 'summary.json').read_text()))
    with np.load(d / 'series.npz') as a, np.load(local / 'series.npz') as b:
        assert a.files == b.files
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])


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
    for d in two_campaigns.values():    # no run of the shipped loop may crash (issue 13 item 4)
        summary = json.loads((d / 'summary.json').read_text())
        assert summary['runs_crashed'] == 0 and summary['crashes'] == [], summary['crashes']
        assert all(r['crashed'] == 'false' for r in _rows(d / 'runs.csv'))
        assert not (d / campaign.CRASH_DIR).exists()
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


@pytest.mark.parametrize('workers', [1, 2])
def test_a_crashed_run_is_recorded_and_the_campaign_goes_on(two_campaigns, tmp_path, monkeypatch,
                                                            workers):
    """One run raises (as the rear-steer ZeroDivisionError did): its traceback is kept, it is
    listed and counted, the detectors skip it, and every other run is the crash-free one."""
    from ftc_tools import headless
    specs = campaign.draw_runs(campaign.load_campaign(), RUNS, 5, DURATION)
    victim = next(s for s in specs if s.split == 'test')     # a held-out run: scoring shrinks
    real = headless.run_headless

    def run_headless(scenario, *args, **kw):
        if scenario.seed == victim.seed:
            raise ZeroDivisionError('float division by zero')
        return real(scenario, *args, **kw)

    # run_spec imports run_headless at call time and the pool forks after the patch, so the
    # in-process loop (1 worker) and the forked workers (2) both see it
    monkeypatch.setattr(headless, 'run_headless', run_headless)
    d = tmp_path / 'c'
    summary = campaign.run_campaign(d, RUNS, workers=workers, seed=5, duration_s=DURATION,
                                    progress=False)
    # the crash record: the traceback with the error, named after the run
    text = (d / campaign.crash_file(victim.index)).read_text()
    assert 'Traceback' in text and 'ZeroDivisionError: float division by zero' in text
    assert f'run {victim.index} ' in text and 'in run_spec' in text
    crash_files = sorted(p.name for p in (d / campaign.CRASH_DIR).iterdir())
    assert crash_files == [f'run-{victim.index}.txt']
    # runs.csv: every run listed; the crashed one without an outcome, the others complete and
    # equal to the crash-free campaign's draws and outcomes (runs do not depend on each other)
    rows, clean = _rows(d / 'runs.csv'), _rows(two_campaigns[1] / 'runs.csv')
    assert [r['run'] for r in rows] == [str(i) for i in range(RUNS)]
    for row, ref in zip(rows, clean):
        if int(row['run']) == victim.index:
            assert row['crashed'] == 'true'
            assert all(row[k] == '' for k in row if k.endswith(('_s', '_frames', '_alarm'))
                       and k not in ('duration_s', 'onset_s'))
            assert row['max_abs_e_m'] == '' and row['left_lane'] == ''
        else:
            assert row['crashed'] == 'false' and row['max_abs_e_m'] != ''
            for key in campaign.RUN_COLUMNS:
                assert row[key] == ref[key], (row['run'], key)
    # summary.json: counted, listed, skipped by the scoring (one held-out run fewer)
    clean_summary = json.loads((two_campaigns[1] / 'summary.json').read_text())
    assert summary['runs_completed'] == RUNS and summary['complete'] and not summary['interrupted']
    assert summary['runs_crashed'] == 1
    error = 'ZeroDivisionError: float division by zero'
    assert summary['crashes'] == [{'run': victim.index, 'scenario': victim.scenario,
                                   'split': 'test', 'error': error,
                                   'traceback': campaign.crash_file(victim.index)}]
    assert summary['held_out_runs'] == clean_summary['held_out_runs'] - 1
    assert any('1 of the 8 finished runs crashed' in n
               and '1 of the crashed runs were held out' in n for n in summary['notes'])
    assert '1 crashed: not scored' in (d / 'summary.md').read_text()
    with np.load(d / 'series.npz') as z:     # what the detectors see: the other runs only
        assert sorted(z['index'].tolist()) == [i for i in range(RUNS) if i != victim.index]
    # scripts/ftc report reads it, skips the crashed run and says so
    report = write_report(d, tmp_path / 'report')[0].read_text()
    assert f'{RUNS} runs, 1 crashed (not scored), {summary["held_out_runs"]} held out' in report
    assert campaign.crash_file(victim.index) in report


def test_a_campaign_whose_runs_all_crash_is_an_error_after_the_records(tmp_path, monkeypatch):
    """Nothing to score: CampaignError (the CLI's one-sentence exit 2), runs.csv and the
    tracebacks written first."""
    from ftc_tools import headless

    def run_headless(*args, **kw):
        raise RuntimeError('plant diverged')

    monkeypatch.setattr(headless, 'run_headless', run_headless)
    with pytest.raises(campaign.CampaignError, match='every run crashed') as err:
        campaign.run_campaign(tmp_path / 'c', 3, seed=5, duration_s=DURATION, progress=False)
    assert '\n' not in str(err.value)
    assert [r['crashed'] for r in _rows(tmp_path / 'c' / 'runs.csv')] == ['true'] * 3
    for i in range(3):
        text = (tmp_path / 'c' / campaign.crash_file(i)).read_text()
        assert 'RuntimeError: plant diverged' in text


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
    # SIGINT as a terminal's Ctrl-C gives it, even when this suite runs as a background job
    # (which starts with SIGINT ignored, and Python then installs no KeyboardInterrupt)
    proc = _ftc('campaign', '--runs', '200', '--workers', '2', '--seed', '3', '--duration', '5',
                '--out', str(out), start_new_session=True,
                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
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
    assert summary['runs_crashed'] == 0
    assert 'INTERRUPTED' in (out / 'summary.md').read_text()
