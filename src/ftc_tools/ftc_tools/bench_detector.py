"""
The learned detector's cost per period and per 20 Hz frame (``scripts/bench_detector``; issue
14 target: <= 50 us per frame in the node).

Runs one headless ``learned_ftc`` drive (the shipped model, or ``--model FILE``) recording
every message, then feeds the detector stage's recorded inputs period by period to a fresh
stage and times what the node does per period besides ROS itself: the plausibility check of
its inputs and its step (online features, and on frame periods the tree and the alarm rule).
Prints the median and p99 per ordinary period and per frame period, best of ``--repeat``.
"""
from __future__ import annotations

import argparse
import time
from typing import Optional, Sequence

import numpy as np


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench_detector', description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='haddad2014_double_lane_change')
    parser.add_argument('--model', help='detector model file (default: the shipped one)')
    parser.add_argument('--repeat', type=int, default=3, help='timed passes (default 3)')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    from fault_monitor.stages import LEARNED_MONITOR
    from ftc_common.plausibility import compile_checks, violations
    from ftc_tools.headless import run_headless

    overrides = {'learned_monitor': {'model_file': args.model}} if args.model else None
    run = run_headless(args.scenario, 'learned_ftc', overrides=overrides)
    p = run.params['learned_monitor']
    rows = run.recorded.rows
    current = LEARNED_MONITOR.current(p)
    stamps = sorted(rows[current[0].topic])
    periods = [{i.key: rows[i.topic][t] for i in current} for t in stamps]
    frame = np.zeros(len(periods), bool)
    best_period, best_frame = np.inf, np.inf
    for _ in range(args.repeat):
        stage = LEARNED_MONITOR.build(p)
        checks = compile_checks(LEARNED_MONITOR, p)
        cost = np.empty(len(periods))
        clock = time.perf_counter
        for k, inputs in enumerate(periods):
            start = clock()
            if not violations(checks, inputs):
                LEARNED_MONITOR.step(stage, p, inputs)
            cost[k] = clock() - start
            frame[k] = stage.output is not None and stage.output.frame
        best_period = min(best_period, float(np.median(cost[~frame])))
        best_frame = min(best_frame, float(np.median(cost[frame])))
        p99 = (float(np.percentile(cost[~frame], 99)), float(np.percentile(cost[frame], 99)))
    alarm = run.alarm_time_s
    print(f'learned detector, {args.scenario} ({len(periods)} periods, {int(frame.sum())} frames; '
          f'alarm at {"none" if alarm is None else f"{alarm:.2f} s"}; model {stage.model_path}):')
    print(f'  per period: median {best_period * 1e6:.1f} us (p99 {p99[0] * 1e6:.1f} us of the last pass)')
    print(f'  per frame period (features + tree + alarm rule): median {best_frame * 1e6:.1f} us '
          f'(p99 {p99[1] * 1e6:.1f} us); target <= 50 us: {"met" if best_frame <= 50e-6 else "NOT met"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
