"""
Campaign throughput (``scripts/bench_campaign``): how many twenty-second closed-loop runs per
second the campaign machinery sustains on this machine, and what a run's loop costs against
its physics.

Draws ``--runs`` runs from the shipped campaign file restricted to its 20 s base scenarios
(the seed-000 lane change and the steady-state circle), runs them with
:func:`ftc_tools.campaign.execute` over ``--workers`` processes (the code
``scripts/ftc campaign`` runs, scoring aside) and prints runs per second, simulated seconds
per wall second, and per run on one core: the period loop alone against the plant kernel's
time for the same simulated time (issue 13's target: loop <= 3x the kernel), the headless run
with its set-up, and the whole run as a campaign worker does it (features and scores
included). First, in this process, a cold run (the first: numba loads the kernels from its
disk cache, or compiles those it has none of) and the warm figure of the same run.
``--campaign-runs N`` also times ``scripts/ftc campaign --runs N`` end to end (start-up,
runs, scoring and writing the directory), as a user runs it.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Optional, Sequence

from ftc_tools.campaign import default_workers, draw_runs, execute, load_campaign, run_spec
from vehicle_sim.scenario import load_scenario

TARGET_RUNS = 1000
#: issue 13: a run's loop <= this many times the plant kernel's time
TARGET_RATIO = 3.0


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench_campaign', description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=40, help='runs to time (default 40)')
    parser.add_argument('--workers', type=int, default=None, help='default: one per core')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--backends', action='store_true',
                        help='also time the dask backend (a local cluster) at 1 and 2 workers '
                             'beside local processes at 1 and 2: its overhead and the scaling')
    parser.add_argument('--campaign-runs', type=int, default=0, metavar='N',
                        help='also time `scripts/ftc campaign --runs N` end to end (default: no)')
    args = parser.parse_args(argv)
    if args.runs < 1 or (args.workers is not None and args.workers < 1) or args.campaign_runs < 0:
        parser.error('--runs and --workers must be >= 1, --campaign-runs >= 0')
    workers = args.workers or default_workers()
    config = load_campaign()
    twenty = tuple(s for s in config.scenarios if load_scenario(s).duration_s == 20.0)
    config = dataclasses.replace(config, scenarios=twenty)
    specs = draw_runs(config, args.runs, args.seed)
    start = time.perf_counter()
    cold = run_spec(specs[0], config)                    # compiles / loads the kernels
    cold_s = time.perf_counter() - start
    start = time.perf_counter()
    warm = run_spec(specs[0], config)
    warm_s = time.perf_counter() - start
    kernel_s = _plant_kernel_s(load_scenario(specs[0].scenario))
    start = time.perf_counter()
    results, interrupted = execute(specs, config, min(workers, len(specs)))
    wall = time.perf_counter() - start
    n = len(results)
    if n == 0:
        print('bench_campaign: interrupted before any run finished')
        return 130
    done = [r for r in results if not r.get('crashed')]
    loop = sum(r['loop_s'] for r in done) / max(1, len(done))
    headless = sum(r['wall_s'] for r in done) / max(1, len(done))
    rate = n / wall
    full = TARGET_RUNS / rate
    ratio = loop / kernel_s
    print(f'campaign throughput ({n} runs of 20 s, {", ".join(twenty)}; {workers} workers, '
          f'configuration {config.configuration}):')
    print(f'  {rate:.2f} runs/s, {rate * 20.0:.0f} simulated s per wall s; '
          f'1000 runs would take {full:.0f} s')
    print(f'  per run on one core: period loop {1e3 * loop:.0f} ms = {ratio:.1f} x the plant '
          f'kernel ({1e3 * kernel_s:.0f} ms for the same 20 s; target <= {TARGET_RATIO:g} x: '
          f'{"met" if ratio <= TARGET_RATIO else "NOT met"}); the headless run with its set-up '
          f'{1e3 * headless:.0f} ms; the whole campaign run (features, scores) '
          f'{1e3 * wall * min(workers, n) / n:.0f} ms')
    print(f'  one run in this process: cold {cold_s:.2f} s (loop {1e3 * cold["loop_s"]:.0f} ms: '
          f'numba loading or compiling the kernels), warm {warm_s:.2f} s '
          f'(loop {1e3 * warm["loop_s"]:.0f} ms)')
    if args.campaign_runs:
        _end_to_end(args.campaign_runs, args.seed)
    if args.backends:
        _compare_backends(specs, config)
    return 130 if interrupted else 0


def _plant_kernel_s(scenario) -> float:
    """The plant kernel's best time for ``scenario``'s duration (one advance() call of every
    step: vehicle_sim.bench's 'kernel' figure)."""
    from vehicle_sim.bench import plant_only

    figure = next(f for f in plant_only(duration_s=scenario.duration_s, dt=scenario.plant_dt_s,
                                        control_period_s=scenario.control_period_s)
                  if 'kernel' in f.name)
    return figure.wall_seconds


def _end_to_end(runs: int, seed: int) -> None:
    """Wall time of ``scripts/ftc campaign --runs N`` in a fresh process (start-up, the runs,
    scoring, writing the directory)."""
    import shutil
    import subprocess
    import sys
    import tempfile

    out = tempfile.mkdtemp(prefix='ftc-bench-campaign-')
    try:
        start = time.perf_counter()
        result = subprocess.run([sys.executable, '-m', 'ftc_tools.cli', 'campaign', '--runs',
                                 str(runs), '--seed', str(seed), '--out', f'{out}/c'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - start
        if result.returncode != 0:
            print(f'  end to end: scripts/ftc campaign --runs {runs} failed: '
                  f'{result.stderr.strip().splitlines()[-1:]}')
            return
        print(f'  end to end: scripts/ftc campaign --runs {runs} (start-up, runs, scoring, '
              f'writing): {wall:.0f} s')
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _compare_backends(specs, config) -> None:
    """Runs per second of local processes and of the dask backend (a local cluster started
    for the timing, its start-up excluded: what a long campaign on a running cluster sees) at 1
    and 2 workers, on the same runs."""
    import logging

    from ftc_tools.dask_backend import ensure_installed
    ensure_installed()
    from distributed import LocalCluster

    print('backends (same runs; the cluster start-up not counted):')
    rates = {}
    for workers in (1, 2):
        start = time.perf_counter()
        execute(specs, config, workers)
        rates[('local', workers)] = len(specs) / (time.perf_counter() - start)
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR) as cluster:
            execute(specs[:workers], config, workers, backend='dask', address=cluster.scheduler_address)
            start = time.perf_counter()
            execute(specs, config, workers, backend='dask', address=cluster.scheduler_address)
            rates[('dask', workers)] = len(specs) / (time.perf_counter() - start)
    for backend in ('local', 'dask'):
        one, two = rates[(backend, 1)], rates[(backend, 2)]
        print(f'  {backend:5s}: 1 worker {one:.2f} runs/s, 2 workers {two:.2f} runs/s '
              f'(x{two / one:.2f})')
    for workers in (1, 2):
        print(f'  dask / local at {workers} worker(s): '
              f'{rates[("dask", workers)] / rates[("local", workers)]:.2f}')


if __name__ == '__main__':
    raise SystemExit(main())
