"""
Campaign throughput (``scripts/bench_campaign``): how many twenty-second closed-loop runs per
second the campaign machinery sustains on this machine.

Draws ``--runs`` runs from the shipped campaign file restricted to its 20 s base scenarios
(the seed-000 lane change and the steady-state circle), runs them with
:func:`ftc_tools.campaign.execute` over ``--workers`` processes (the code
``scripts/ftc campaign`` runs, scoring aside) and prints runs per second, simulated seconds
per wall second, the wall time one run costs a core, and the time 1,000 such runs would take
against issue 6's target (<= 120 s). A warm-up run in this process first compiles the numba
plant kernel (its cache then serves the workers).
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Optional, Sequence

from ftc_tools.campaign import default_workers, draw_runs, execute, load_campaign, run_spec
from vehicle_sim.scenario import load_scenario

TARGET_RUNS, TARGET_S = 1000, 120.0


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench_campaign', description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=40, help='runs to time (default 40)')
    parser.add_argument('--workers', type=int, default=None, help='default: one per core')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--backends', action='store_true',
                        help='also time the dask backend (a local cluster) at 1 and 2 workers '
                             'beside local processes at 1 and 2: its overhead and the scaling')
    args = parser.parse_args(argv)
    if args.runs < 1 or (args.workers is not None and args.workers < 1):
        parser.error('--runs and --workers must be >= 1')
    workers = args.workers or default_workers()
    config = load_campaign()
    twenty = tuple(s for s in config.scenarios if load_scenario(s).duration_s == 20.0)
    config = dataclasses.replace(config, scenarios=twenty)
    specs = draw_runs(config, args.runs, args.seed)
    run_spec(dataclasses.replace(specs[0], duration_s=1.0, index=-1), config)     # warm-up
    start = time.perf_counter()
    results, interrupted = execute(specs, config, min(workers, len(specs)))
    wall = time.perf_counter() - start
    n = len(results)
    if n == 0:
        print('bench_campaign: interrupted before any run finished')
        return 130
    per_core = sum(r['wall_s'] for r in results) / n
    rate = n / wall
    full = TARGET_RUNS / rate
    print(f'campaign throughput ({n} runs of 20 s, {", ".join(twenty)}; {workers} workers, '
          f'configuration {config.configuration}):')
    print(f'  {rate:.2f} runs/s, {rate * 20.0:.0f} simulated s per wall s; '
          f'{1e3 * per_core:.0f} ms of loop per run on one core')
    print(f'  1000 runs would take {full:.0f} s (target <= {TARGET_S:.0f} s: '
          f'{"met" if full <= TARGET_S else "NOT met"})')
    if args.backends:
        _compare_backends(specs, config)
    return 130 if interrupted else 0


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
