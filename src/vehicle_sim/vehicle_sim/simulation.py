"""One closed-loop simulation, stepped one control period at a time (pure python, no rclpy).

:class:`Simulation` owns the plant, the sensors, the reference path and the fault schedule of
a scenario. The simulator node publishes what :meth:`Simulation.outputs` returns and feeds the
received commands to :meth:`Simulation.step`; an offline runner can call the same two methods
in the same order, so the graph and a headless run cannot drift apart.

Time is kept as an integer count of control periods (``k``), so ``t_k = k * period`` is exact
and message stamps match between the simulator and the nodes that answer it.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ftc_common.paths import Path, Projection
from ftc_common.vehicle import vehicle_params
from ftc_common.vehicle import VehicleParams

from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import Plant, PlantInputs, PlantTruth, frozen_instance
from vehicle_sim.scenario import Scenario
from vehicle_sim.sensors import Measurement, Sensors


@dataclass(frozen=True)
class FaultTransition:
    """A fault that became active (``active=True``) or ended during the last step."""

    spec: FaultSpec
    active: bool
    t: float


@dataclass(frozen=True)
class StepOutputs:
    """Everything the simulator publishes for sample ``k`` (time ``t``)."""

    k: int
    t: float
    truth: PlantTruth
    measurement: Measurement
    #: noisy pose projected on the exact path (what the path tracker computes from the sensed
    #: odometry and the published path; None with project_sensed=False)
    sensed: Projection | None
    true: Projection         # true pose projected on the path: for metrics only
    reference_speed: float


@dataclass
class Simulation:
    """A scenario's plant, sensors and path, advanced in control periods."""

    scenario: Scenario
    vehicle: VehicleParams = field(init=False)
    path: Path = field(init=False)
    plant: Plant = field(init=False)
    sensors: Sensors = field(init=False)
    k: int = 0
    #: also project the sensed pose on the path (StepOutputs.sensed) for offline loops that
    #: have no path tracker; the simulator node and the headless runner leave it to the tracker
    project_sensed: bool = True

    def __post_init__(self) -> None:
        sc = self.scenario
        self.vehicle = vehicle_params(sc.vehicle, sc.plant_vehicle_overrides)   # cached parse
        self.path = sc.make_path()
        self.substeps = int(round(sc.control_period_s / sc.plant_dt_s))
        x0, y0, heading0 = self.path.pose_at(0.0)
        e0, psi0 = sc.initial_lateral_offset_m, sc.initial_heading_error_rad
        self.plant = Plant(self.vehicle, mu=sc.mu, dt=sc.plant_dt_s,
                           x0=x0 - e0 * math.sin(heading0), y0=y0 + e0 * math.cos(heading0),
                           heading0=heading0 + psi0, speed0=sc.speed, faults=sc.faults)
        self.sensors = Sensors(sc.sensors, seed=sc.seed)
        # The run starts at the path's s = 0 (offset e0, psi0 from it): both projections track
        # from there. A global first search could pick another branch where the path comes
        # back to its start (a closed circle: s = length), and the tracked s would then run
        # off the path's end onto its straight extension (found by noisy campaign runs).
        self._s_sensed: float | None = 0.0
        self._s_true: float | None = 0.0
        self._was_active: dict[FaultSpec, bool] = {f: False for f in sc.faults}

    @property
    def period(self) -> float:
        return self.scenario.control_period_s

    @property
    def t(self) -> float:
        """Time of sample k [s]."""
        return self.k * self.scenario.control_period_s

    @property
    def n_steps(self) -> int:
        """Number of control periods in the run."""
        return int(round(self.scenario.duration_s / self.scenario.control_period_s))

    @property
    def finished(self) -> bool:
        return self.k >= self.n_steps

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the plant's and the sensors' kernels on a
        scratch copy (this simulation's state, noise stream and faults untouched): the
        simulator node calls it while it starts, so its first sample does not stall."""
        scratch = copy.deepcopy(self)
        scratch.outputs()
        scratch.step(PlantInputs(front_steer=0.0, wheel_torque=np.zeros(4)))
        scratch.outputs()

    def outputs(self) -> StepOutputs:
        """Truth, sensor values and path projections at the current sample (draws sensor noise once)."""
        truth = self.plant.truth()
        meas = self.sensors.measure(truth)
        project = self.path.project
        sensed = None
        if self.project_sensed:
            sensed = project(meas.x, meas.y, meas.heading, s_hint=self._s_sensed)
            self._s_sensed = sensed.s
        true = project(truth.x, truth.y, truth.heading, s_hint=self._s_true)
        self._s_true = true.s
        sc = self.scenario
        return frozen_instance(StepOutputs, {
            'k': self.k, 't': self.k * sc.control_period_s, 'truth': truth, 'measurement': meas,
            'sensed': sensed, 'true': true, 'reference_speed': sc.speed})

    def step(self, inputs: PlantInputs) -> list[FaultTransition]:
        """Hold ``inputs`` over one control period; return the fault transitions it crossed."""
        self.plant.advance(self.substeps, inputs)
        self.k += 1
        return self._transitions()

    def inject(self, spec: FaultSpec) -> None:
        """Add a fault at run time (onset in sim time; may be now)."""
        self.plant.add_fault(spec)
        self._was_active[spec] = False

    def _transitions(self) -> list[FaultTransition]:
        # Plant faults act from the first plant step at or after onset, so "active at t_k"
        # is the same test the plant applies.
        out = []
        for spec, was in self._was_active.items():
            now = spec.active(self.t)
            if now != was:
                self._was_active[spec] = now
                out.append(FaultTransition(spec, now, self.t))
        return out
