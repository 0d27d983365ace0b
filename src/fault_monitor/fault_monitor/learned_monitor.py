"""
The learned fault detector online (docs/equations.md 3.6), pure (no rclpy, no scikit-learn).

Per control period k the detector takes the values the campaigns' features are made of
(:data:`fault_monitor.features.SERIES`: the sensed path projection, IMU yaw rate, GNSS
position, the observer's output error, the fault estimate g_hat, the actuator state and the
commands of period k), computes the frame features with :class:`OnlineFeatures` (the code the
campaigns train on) and, on every frame sample (20 Hz), P(faulty) with the trained tree
(:class:`fault_monitor.tree_model.TreeModel`). As the campaigns score the tree: frames before
``arm_s`` are not judged (the observer and the estimator are still converging), a judged
frame is faulty when P(faulty) > the model's ``probability_threshold``, and
``debounce_frames`` faulty frames in a row trip the alarm, which then stays (latched; rear
steering is switched in from it on). A model with an isolation tree then names the failed
actuator and the fault kind (:class:`fault_monitor.isolation.IsolationVote`: the class
probabilities of the alarm frame and the following ones summed, decided once).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

from fault_monitor.features import FEATURES, MODEL_DT_S, OnlineFeatures, frame_stride
from fault_monitor.isolation import Isolation, IsolationVote
from fault_monitor.monitor import NOMINAL, REAR_STEER_ACTIVE
from fault_monitor.tree_model import ModelFileError, TreeModel
from ftc_common.vehicle import VehicleParams

#: tolerance of the arming time against the frame stamps (the campaigns' 1e-9 s)
_ARM_TOL = 1e-9
#: the learned detector's alarm source (as MonitorOutput.alarm_source names the threshold
#: monitor's)
SOURCE_TREE = 'tree'


@dataclass(frozen=True)
class LearnedOutput:
    """The detector after one period: ``frame`` (this period was a frame sample),
    ``judged`` (... and armed), ``probability`` P(faulty) of the newest judged frame (0 before
    any), ``faulty_frames`` the current run of faulty frames, the latched ``alarm`` and its
    ``alarm_time`` [s] (None before), ``isolation`` (None until decided)."""

    t: float
    frame: bool
    judged: bool
    probability: float
    faulty_frames: int
    alarm: bool
    alarm_time: Optional[float]
    isolation: Optional[Isolation] = None

    @property
    def mode(self) -> int:
        return REAR_STEER_ACTIVE if self.alarm else NOMINAL

    @property
    def alarm_source(self) -> str:
        """What tripped the alarm ('' before it), as :class:`MonitorOutput` says it."""
        return SOURCE_TREE if self.alarm else ''


def _columns(names: Sequence[str]) -> Optional[tuple[int, ...]]:
    """Where a model's features are in this version's row (None: the row as it is)."""
    unknown = [f for f in names if f not in FEATURES]
    if unknown:
        raise ModelFileError(f"the detector model reads feature(s) {', '.join(unknown)} that "
                             f"this version does not compute ({', '.join(FEATURES)})")
    order = tuple(FEATURES.index(f) for f in names)
    return None if order == tuple(range(len(FEATURES))) else order


class LearnedMonitor:
    """Online features -> tree -> debounced, latched alarm (module docstring)."""

    def __init__(self, model: TreeModel, period: float, vehicle: VehicleParams,
                 model_dt: float = MODEL_DT_S, arm_s: Optional[float] = None) -> None:
        self.model = model
        # each tree's columns in this version's feature row
        self._order = _columns(model.features)
        self._iso_order = None if model.isolation is None else _columns(model.isolation.features)
        self.arm_s = model.arm_s if arm_s is None else float(arm_s)
        self.features = OnlineFeatures(period, frame_stride(period, model.frame_period_s),
                                       vehicle, model_dt)
        self._vote = None if model.isolation is None else IsolationVote(model.isolation)
        self.reset()

    def reset(self) -> None:
        self.features.reset()
        if self._vote is not None:
            self._vote.reset()
        self._count = 0
        self._probability = 0.0
        self._alarm_time: Optional[float] = None
        self.last_row: Optional[tuple[float, ...]] = None

    @property
    def alarm(self) -> bool:
        return self._alarm_time is not None

    def step(self, t: float, lateral_offset: float, heading_error: float,
             g_hat: Sequence[float], yaw_rate: float, speed: float, curvature: float,
             output_error: Sequence[float], position: Sequence[float],
             front_steer_measured: float, front_steer_command: float,
             wheel_torque_applied: Sequence[float],
             wheel_torque_command: Sequence[float]) -> LearnedOutput:
        """One period at stamp ``t`` [s] (the values of :meth:`OnlineFeatures.update`)."""
        row = self.features.update(lateral_offset, heading_error, g_hat, yaw_rate, speed,
                                   curvature, output_error, position, front_steer_measured,
                                   front_steer_command, wheel_torque_applied,
                                   wheel_torque_command)
        judged = False
        vote = self._vote
        if row is not None:
            self.last_row = row
            if t >= self.arm_s - _ARM_TOL:
                judged = True
                order = self._order
                self._probability = self.model.probability(
                    row if order is None else tuple(row[j] for j in order))
                faulty = self._probability > self.model.probability_threshold
                self._count = self._count + 1 if faulty else 0
                if self._count >= self.model.debounce_frames and self._alarm_time is None:
                    self._alarm_time = float(t)
                if self._alarm_time is not None and vote is not None:
                    order = self._iso_order
                    vote.add(row if order is None else tuple(row[j] for j in order))
            else:
                self._count = 0
        return LearnedOutput(t=float(t), frame=row is not None, judged=judged,
                             probability=self._probability, faulty_frames=self._count,
                             alarm=self.alarm, alarm_time=self._alarm_time,
                             isolation=None if vote is None else vote.result)


__all__ = ['LearnedMonitor', 'LearnedOutput', 'SOURCE_TREE']
