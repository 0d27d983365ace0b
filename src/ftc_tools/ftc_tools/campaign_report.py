"""
``scripts/ftc report CAMPAIGN_DIR``: tables and PNG plots of a campaign directory.

Reads what ``scripts/ftc campaign`` wrote (campaign.yaml, runs.csv, series.npz,
summary.json), re-scores the held-out runs with the same functions
(:func:`ftc_tools.campaign.score`; the tree is retrained on the same runs with the same
seed, so it is the campaign's tree; crashed runs, ``crashed`` in runs.csv, have no series and
are skipped, and the report counts them) and writes to OUT:

* ``report.md``: the summary table (seed 002's FD rate, loss rate and FD time per frame,
  frame false positives, run detection and false-alarm rates, median / p95 delay), the run
  detection rate per fault kind, and the threshold sweeps;
* ``delay_distribution.png``: detection delay (alarm - onset) per detector;
* ``detection_by_kind.png``: run detection rate per fault kind and detector;
* ``threshold_sweep.png``: detection rate and false-alarm rate of each detector as its
  threshold varies (||g_hat|| and |r| thresholds, the tree's probability threshold), with
  the campaign's operating points marked;
* ``isolation_confusion.png``: the fault isolation's confusion matrix (failed -> isolated
  actuator) over the held-out runs the tree detected;
* ``envelope.png`` (a campaign that draws its configuration or operating point, e.g.
  ``--campaign envelope``): max |e| against speed and friction per configuration, feasible
  and infeasible draws and crashed runs marked; report.md then has the envelope table (per
  configuration, feasible and infeasible draws: runs in lane, max |e| percentiles, crashes).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ftc_tools.campaign import (DETECTORS, CampaignConfig, CampaignError, RunSpec, ThresholdDetector,
                                by_kind, crash_file, envelope_summary, envelope_table,
                                envelope_text, isolation_summary, load_campaign, load_series,
                                observability_summary, observability_text, score, summaries,
                                summary_table, threshold_text)
from vehicle_sim.faults import FaultSpec

#: Threshold grids of the sweeps.
SWEEPS = {
    'residual': tuple(float(v) for v in np.round(np.geomspace(0.02, 1.0, 12), 4)),
    'g_hat': tuple(float(v) for v in np.round(np.geomspace(0.1, 6.0, 14), 4)),
    'tree': tuple(float(v) for v in np.round(np.linspace(0.1, 0.9, 9), 2)) + (0.95, 0.99),
}
_UNITS = {'residual': '|r| threshold [m]', 'g_hat': '||g_hat|| threshold', 'tree': 'P(faulty) threshold'}


def _float(text: str) -> Optional[float]:
    return float(text) if text not in ('', None) else None


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a runs.csv, as written (text)."""
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def read_specs(path: Path, config: Optional[CampaignConfig] = None) -> list[RunSpec]:
    """The runs of a runs.csv (RunSpec of each row, as :func:`ftc_tools.campaign.draw_run`
    drew it under ``config``, the campaign.yaml beside it: the operating point where it draws
    one; its configuration for files written before that column existed)."""
    env = config.envelope if config is not None else None

    def drawn(row: dict, key: str, drawn_range: Any, default: Optional[float]) -> Optional[float]:
        return _float(row[key]) if drawn_range is not None and row.get(key) else default
    specs = []
    with open(path, newline='') as fh:
        for row in csv.DictReader(fh):
            fault = None
            if row['fault_kind'] != 'none':
                fault = FaultSpec(kind=row['fault_kind'], target=row['fault_target'],
                                  magnitude=float(row['magnitude']), onset_s=float(row['onset_s']),
                                  frequency_hz=_float(row['frequency_hz']) or 0.0)
            specs.append(RunSpec(
                int(row['run']), row['scenario'], float(row['duration_s']), int(row['noise_seed']),
                fault, row['split'],
                row.get('configuration') or (config.configurations[0] if config else 'passive_ftc'),
                drawn(row, 'speed_mps', env and env.speed_mps, None),
                drawn(row, 'mu', env and env.mu, None),
                drawn(row, 'mass_scale', env and env.plant_mass_scale, 1.0),
                drawn(row, 'yaw_inertia_scale', env and env.plant_yaw_inertia_scale, 1.0),
                _float(row.get('noise_scale') or '') or 1.0,
                tuple((k, float(row[k])) for k, _ in (config.sensor_draws.biases if config else ())
                      if row.get(k))))
    return specs


def read_crashed(path: Path) -> list[int]:
    """Indices of the crashed runs of a runs.csv (none for directories written before the
    ``crashed`` column existed)."""
    with open(path, newline='') as fh:
        return [int(row['run']) for row in csv.DictReader(fh) if row.get('crashed') == 'true']


def load_campaign_dir(directory: Path):
    """(config, specs, series, summary) of a campaign directory; CampaignError if incomplete."""
    directory = Path(directory)
    if not directory.is_dir():
        raise CampaignError(f'{directory} is not a directory')
    missing = [n for n in ('campaign.yaml', 'runs.csv', 'series.npz', 'summary.json')
               if not (directory / n).is_file()]
    if missing:
        raise CampaignError(f'{directory} is not a campaign directory (missing {", ".join(missing)}); '
                            'write one with scripts/ftc campaign')
    try:
        config = load_campaign(directory / 'campaign.yaml')
        specs = read_specs(directory / 'runs.csv', config)
        crashed = set(read_crashed(directory / 'runs.csv'))
        series = load_series(directory / 'series.npz')
        summary = json.loads((directory / 'summary.json').read_text())
    except (KeyError, ValueError, OSError) as err:
        if isinstance(err, CampaignError):
            raise
        raise CampaignError(f'{directory}: unreadable campaign files ({type(err).__name__}: {err})') from None
    if set(series) != {s.index for s in specs} - crashed:     # crashed runs have no series
        raise CampaignError(f'{directory}: runs.csv and series.npz list different runs')
    return config, specs, series, summary


def sweep(config, specs: Sequence[RunSpec], series, seed: int, tree) -> dict[str, list[dict]]:
    """Per detector and threshold (SWEEPS): its summary on the held-out runs."""
    out: dict[str, list[dict]] = {name: [] for name in DETECTORS}
    for name in DETECTORS:
        if name == 'tree' and tree is None:
            continue
        for th in SWEEPS[name]:
            kw: dict[str, Any] = {'tree': tree}
            if name == 'residual':
                kw['residual'] = ThresholdDetector(th, config.residual.debounce)
            elif name == 'g_hat':
                kw['g_hat'] = ThresholdDetector(th, config.g_hat.debounce)
            else:
                kw['tree_threshold'] = ThresholdDetector(th, config.tree_threshold.debounce)
            scored = score(specs, series, config, seed, splits=('test',), isolate=False, **kw)
            s = summaries(scored)[name]
            out[name].append({'threshold': th, **dataclasses.asdict(s)})
    return out


def _cell(v: Any, fmt: str) -> str:
    return '-' if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def plot_delays(held_out, path: Path) -> Path:
    fig = Figure(figsize=(7, 4), layout='constrained')
    ax = fig.add_subplot()
    names = list(held_out.outcomes)
    data = [[o.delay_s for o in held_out.outcomes[n] if o.delay_s is not None] for n in names]
    for i, d in enumerate(data):
        if d:
            ax.boxplot([d], positions=[i], widths=0.5, showfliers=True)
            ax.scatter(np.full(len(d), i) + np.random.default_rng(i).uniform(-0.15, 0.15, len(d)),
                       d, s=6, alpha=0.4)
    ax.set_xticks(range(len(names)), [f'{n}\n({len(d)} detected)' for n, d in zip(names, data)])
    ax.axhline(0.3, color='grey', ls='--', lw=0.8, label='0.3 s target (median)')
    ax.set_ylabel('detection delay: alarm - onset [s]')
    ax.set_title('Detection delay per detector (held-out runs)')
    ax.legend(loc='upper right')
    return _save(fig, path)


def plot_by_kind(rates: dict[str, dict[str, float]], path: Path) -> Path:
    fig = Figure(figsize=(8, 4), layout='constrained')
    ax = fig.add_subplot()
    kinds = sorted({k for r in rates.values() for k in r})
    width = 0.8 / max(len(rates), 1)
    for j, (name, r) in enumerate(rates.items()):
        ax.bar(np.arange(len(kinds)) + j * width, [r.get(k, np.nan) for k in kinds], width, label=name)
    ax.set_xticks(np.arange(len(kinds)) + 0.4 - width / 2, kinds, rotation=20, ha='right')
    ax.set_ylabel('faulty runs detected [%]')
    ax.set_ylim(0, 105)
    ax.set_title('Run detection rate by fault kind (held-out runs)')
    ax.legend()
    return _save(fig, path)


def plot_confusion(isolation: dict[str, Any], path: Path) -> Path:
    """The isolation's confusion matrix: true failed actuator (rows) -> isolated actuator
    (columns), counts and row shares, over the held-out runs the tree detected."""
    confusion = isolation['confusion']
    truth = sorted(confusion)
    predicted = sorted({p for row in confusion.values() for p in row} | set(truth))
    counts = np.array([[confusion[t].get(p, 0) for p in predicted] for t in truth], dtype=float)
    share = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1.0)
    fig = Figure(figsize=(1.3 * len(predicted) + 2.5, 0.7 * len(truth) + 2.0), layout='constrained')
    ax = fig.add_subplot()
    ax.imshow(share, cmap='Blues', vmin=0.0, vmax=1.0)
    for i in range(len(truth)):
        for j in range(len(predicted)):
            if counts[i, j]:
                ax.text(j, i, f'{int(counts[i, j])}\n{100 * share[i, j]:.0f} %', ha='center',
                        va='center', fontsize=8, color='white' if share[i, j] > 0.6 else 'black')
    ax.set_xticks(range(len(predicted)), predicted, rotation=30, ha='right')
    ax.set_yticks(range(len(truth)), truth)
    ax.set_xlabel('isolated actuator')
    ax.set_ylabel('failed actuator')
    ax.set_title(f"Fault isolation ({isolation['detected_runs']} detected held-out runs): "
                 f"actuator {_cell(isolation['actuator_accuracy_pct'], '{:.1f}')} %, "
                 f"+ kind {_cell(isolation['kind_accuracy_pct'], '{:.1f}')} %", fontsize=9)
    return _save(fig, path)


def plot_sweep(sweeps: dict[str, list[dict]], operating: dict[str, float], path: Path) -> Path:
    fig = Figure(figsize=(11, 3.8), layout='constrained')
    axes = fig.subplots(1, len(DETECTORS))
    for ax, name in zip(axes, DETECTORS):
        rows = sweeps.get(name) or []
        if not rows:
            ax.text(0.5, 0.5, 'not trained', ha='center', transform=ax.transAxes)
            continue
        th = [r['threshold'] for r in rows]
        ax.plot(th, [r['detection_rate_pct'] for r in rows], 'o-', label='detected faulty runs %')
        ax.plot(th, [r['false_alarm_rate_pct'] for r in rows], 's-', label='false-alarm runs %')
        ax.plot(th, [r['fd_rate_pct'] for r in rows], '^-', ms=4, label='FD rate % (frames)')
        if name in operating:
            ax.axvline(operating[name], color='grey', ls='--', lw=0.8)
        if name != 'tree':
            ax.set_xscale('log')
        ax.set_xlabel(_UNITS[name])
        ax.set_title(name)
        ax.set_ylim(-2, 102)
    axes[0].set_ylabel('%')
    axes[0].legend(fontsize=7, loc='center left')
    fig.suptitle('Threshold sweep (held-out runs); dashed: the campaign\'s threshold')
    return _save(fig, path)


def plot_envelope(rows: Sequence[dict[str, str]], path: Path) -> Path:
    """max |e| against speed and road friction, a panel per configuration: colour max |e|
    (log scale), circles feasible draws, crosses infeasible ones, black x crashed runs."""
    from matplotlib.colors import LogNorm

    confs = sorted({r['configuration'] for r in rows})
    cols = min(len(confs), 3)
    nrows = -(-len(confs) // cols)
    fig = Figure(figsize=(4.2 * cols + 1.0, 3.6 * nrows), layout='constrained')
    axes = np.atleast_1d(fig.subplots(nrows, cols, squeeze=False)).ravel()
    done = [r for r in rows if r['crashed'] != 'true']
    e_all = np.array([float(r['max_abs_e_m']) for r in done]) if done else np.ones(1)
    norm = LogNorm(vmin=max(float(e_all.min()), 1e-3), vmax=max(float(e_all.max()), 2e-3))
    mappable = None
    for ax, conf in zip(axes, confs):
        for flag, marker, label in (('true', 'o', 'feasible'), ('false', 'X', 'infeasible')):
            group = [r for r in done if r['configuration'] == conf and r['feasible'] == flag]
            if group:
                mappable = ax.scatter([float(r['speed_mps']) for r in group],
                                      [float(r['mu']) for r in group],
                                      c=[max(float(r['max_abs_e_m']), 1e-3) for r in group],
                                      norm=norm, cmap='viridis', marker=marker, s=18,
                                      edgecolors='none', label=f'{label} ({len(group)})')
        crashed = [r for r in rows if r['configuration'] == conf and r['crashed'] == 'true']
        if crashed:
            ax.scatter([float(r['speed_mps']) for r in crashed], [float(r['mu']) for r in crashed],
                       marker='x', color='black', s=30, label=f'crashed ({len(crashed)})')
        ax.set_title(conf)
        ax.set_xlabel('speed [m/s]')
        ax.set_ylabel('road friction mu')
        ax.legend(fontsize=7, loc='lower right')
    for ax in axes[len(confs):]:
        ax.set_visible(False)
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes[:len(confs)]), label='max |e| [m] (true lateral offset)')
    fig.suptitle('Path following over the envelope: max |e| against speed and friction')
    return _save(fig, path)


def write_report(campaign_dir: Path, out: Path) -> list[Path]:
    """Write report.md and the PNGs to ``out``; returns their paths (report.md first)."""
    config, specs, series, summary = load_campaign_dir(campaign_dir)
    crashed = read_crashed(Path(campaign_dir) / 'runs.csv')
    seed = int(summary['seed'])
    scored = score(specs, series, config, seed)       # trains the tree on the 'train' runs
    held_out = scored.only(specs, 'test')
    if not held_out.runs:
        raise CampaignError(f'{campaign_dir}: no held-out run to score; run a larger campaign')
    sums = summaries(held_out)
    rates = by_kind(specs, held_out)
    sweeps = sweep(config, specs, series, seed, scored.tree)
    out.mkdir(parents=True, exist_ok=True)
    spec_of = {s.index: s for s in specs}     # runs.csv of an interrupted campaign has gaps
    faulty = sum(1 for i in held_out.runs if spec_of[i].fault is not None)
    lines = [summary_table(sums, f'# Campaign {campaign_dir.name}: seed {seed}, '
                                 f'{len(specs)} runs, {len(crashed)} crashed (not scored), '
                                 f'{len(held_out.runs)} held out ({faulty} faulty)'),
             '', threshold_text(config, held_out.thresholds),
             '', observability_text(observability_summary(specs, scored), isolation_summary(specs, held_out)),
             '', '## Run detection rate by fault kind [%]', '',
             '| fault kind | runs | ' + ' | '.join(rates) + ' |', '|---|---|' + '---|' * len(rates)]
    kinds = sorted({k for r in rates.values() for k in r})
    kind_count = {k: sum(1 for i in held_out.runs
                         if spec_of[i].fault and spec_of[i].fault.kind == k) for k in kinds}
    for k in kinds:
        lines.append(f'| {k} | {kind_count[k]} | ' + ' | '.join(
            _cell(rates[n].get(k), '{:.1f}') for n in rates) + ' |')
    lines += ['', '## Threshold sweeps (held-out runs)', '']
    for name, rows in sweeps.items():
        if not rows:
            continue
        lines += [f'### {name} ({_UNITS[name]})', '',
                  '| threshold | detected runs % | false-alarm runs % | FD rate % | loss rate % | median delay s |',
                  '|---|---|---|---|---|---|']
        for r in rows:
            lines.append(f"| {r['threshold']:g} | {_cell(r['detection_rate_pct'], '{:.1f}')} | "
                         f"{_cell(r['false_alarm_rate_pct'], '{:.1f}')} | {_cell(r['fd_rate_pct'], '{:.2f}')} | "
                         f"{_cell(r['loss_rate_pct'], '{:.2f}')} | {_cell(r['median_delay_s'], '{:.3f}')} |")
        lines.append('')
    notes = held_out.notes + scored.notes
    if crashed:
        held = sum(1 for i in crashed if spec_of[i].split == 'test')
        notes.append(f"crashed runs, skipped by every detector: {', '.join(map(str, crashed))} "
                     f"({held} of them held out; tracebacks: "
                     f"{', '.join(crash_file(i) for i in crashed)})")
    rows = read_rows(Path(campaign_dir) / 'runs.csv')
    envelope = (config.envelope.drawn or len(config.configurations) > 1) and 'feasible' in rows[0]
    if envelope:
        lines += [envelope_table(envelope_summary(rows), '## Path following over the envelope '
                                 '(all finished runs, both splits)'), '', envelope_text(config),
                  '', '![max |e| over the envelope](envelope.png)', '']
    lines += [f'note: {n}' for n in notes]
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n')
    (out / 'sweeps.json').write_text(json.dumps(sweeps, indent=2) + '\n')
    written = [report, out / 'sweeps.json', plot_delays(held_out, out / 'delay_distribution.png'),
               plot_by_kind(rates, out / 'detection_by_kind.png'),
               plot_sweep(sweeps, held_out.thresholds, out / 'threshold_sweep.png')]
    if envelope:
        written.append(plot_envelope(rows, out / 'envelope.png'))
    isolation = isolation_summary(specs, held_out)
    if isolation['frames'] is not None and isolation['detected_runs']:
        written.append(plot_confusion(isolation, out / 'isolation_confusion.png'))
        report.write_text(report.read_text() + '\n![fault isolation](isolation_confusion.png)\n')
    return written


__all__ = ['SWEEPS', 'load_campaign_dir', 'plot_confusion', 'plot_envelope', 'read_crashed', 'read_rows', 'read_specs',
           'sweep', 'write_report']
