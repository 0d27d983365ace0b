"""Speed benchmarks of the simulator, printed as a table (run: ``scripts/bench_sim``).

Each figure is one function returning :class:`Figure` rows; :data:`FIGURES` lists them and
:func:`main` prints them. A closed-loop figure (plant + observer + controller + allocation,
or the node graph) can be added later as another function appended to :data:`FIGURES`.

Timings are wall-clock (``time.perf_counter``) after a warm-up run that triggers (or loads
from cache) the numba compilation; the best of ``repeat`` runs is reported, as timeit does,
because slower runs measure other load on the machine, not the code.
"""
from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ftc_common.vehicle import load_vehicle_params
from vehicle_sim.plant import Plant, PlantInputs


@dataclass(frozen=True)
class Figure:
    """One benchmark result row."""

    name: str
    sim_seconds: float    # simulated time per run [s]
    wall_seconds: float   # best wall time per run [s]
    steps: int            # plant RK4 steps per run

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_seconds / self.wall_seconds

    @property
    def us_per_step(self) -> float:
        """Wall microseconds per plant step."""
        return 1e6 * self.wall_seconds / self.steps


def _slalom_inputs(t: float) -> PlantInputs:
    """A representative command: 0.5 Hz steering sine and a moderate drive torque."""
    return PlantInputs(front_steer=0.03 * math.sin(math.pi * t), wheel_torque=np.full(4, 60.0))


def _best_time(run: Callable[[], None], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def plant_only(duration_s: float = 20.0, dt: float = 1e-3, control_period_s: float = 0.01,
               repeat: int = 5) -> list[Figure]:
    """Plant alone at 1 kHz: one advance() per control period (as the simulator node calls
    it, with truth() after each), and the whole run in a single advance() (kernel only).
    """
    params = load_vehicle_params()
    steps_per_period = round(control_period_s / dt)
    periods = round(duration_s / control_period_s)
    total_steps = periods * steps_per_period

    def per_period() -> None:
        plant = Plant(params, mu=0.8, dt=dt, speed0=20.0)
        for _ in range(periods):
            plant.advance(steps_per_period, _slalom_inputs(plant.t))
            plant.truth()

    def one_call() -> None:
        plant = Plant(params, mu=0.8, dt=dt, speed0=20.0)
        plant.advance(total_steps, _slalom_inputs(0.0))

    Plant(params, mu=0.8, dt=dt, speed0=20.0).advance(10, _slalom_inputs(0.0))  # JIT warm-up
    label = f"{control_period_s * 1e3:g} ms periods"
    return [
        Figure(f"plant, advance()+truth() per {label}", periods * control_period_s,
               _best_time(per_period, repeat), total_steps),
        Figure("plant, one advance() call (kernel)", total_steps * dt,
               _best_time(one_call, repeat), total_steps),
    ]


#: Benchmark functions run by main(), in order; each returns its rows.
FIGURES: list[Callable[..., list[Figure]]] = [plant_only]


def format_table(rows: Sequence[Figure]) -> str:
    """Fixed-width table: name, simulated s, wall s, real-time factor, us per plant step."""
    header = f"{'figure':<52} {'sim s':>7} {'wall s':>8} {'x real time':>12} {'us/step':>8}"
    lines = [header, "-" * len(header)]
    for f in rows:
        lines.append(f"{f.name:<52} {f.sim_seconds:>7.1f} {f.wall_seconds:>8.3f} "
                     f"{f.real_time_factor:>12.1f} {f.us_per_step:>8.2f}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run every benchmark of FIGURES and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (best is kept)")
    args = parser.parse_args(argv)
    if not (args.duration > 0.0 and args.repeat >= 1):
        parser.error("--duration must be > 0 and --repeat >= 1")
    rows: list[Figure] = []
    for figure in FIGURES:
        rows.extend(figure(duration_s=args.duration, repeat=args.repeat))
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
