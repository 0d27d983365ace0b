"""
The healthy actuator model (ftc_common.actuator_model, docs/equations.md 3.7) is the plant's own
front servo and motor lags: fed with the commands a plant was given, it reproduces the plant's
front road-wheel angle and delivered torques bit for bit while no fault acts (the same RK4
arithmetic on decoupled states), and differs exactly on the faulty actuator once one does.
"""
from __future__ import annotations

from ftc_common.actuator_model import ActuatorModel
from ftc_common.vehicle import vehicle_params
from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import Plant, PlantInputs
import numpy as np

PARAMS = vehicle_params('chen2019')
DT, SUBSTEPS = 1e-3, 10


def _drive(faults=(), n=1200, seed=2, hold=150):
    """A plant driven by random steps of steering (beyond the rate limit and the end stop)
    and torque (beyond the motor limit); its commands and actuator outputs per period."""
    rng = np.random.default_rng(seed)
    plant = Plant(PARAMS, mu=0.9, dt=DT, speed0=15.0, faults=faults)
    front = np.repeat(rng.uniform(-1.0, 1.0, n // hold + 1), hold)[:n]
    torque = np.repeat(rng.uniform(-600.0, 600.0, (n // 20 + 1, 4)), 20, axis=0)[:n]
    angle, delivered = [plant.truth().front_steer_angle], [plant.truth().applied_torque.copy()]
    for k in range(n):
        plant.advance(SUBSTEPS, PlantInputs(front_steer=float(front[k]), wheel_torque=torque[k].copy()))
        truth = plant.truth()
        angle.append(truth.front_steer_angle)
        delivered.append(truth.applied_torque.copy())
    return front, torque, np.array(angle), np.array(delivered)


def test_model_is_the_fault_free_plant_bit_for_bit():
    front, torque, angle, delivered = _drive()
    model_angle, model_torque = ActuatorModel(PARAMS, DT, SUBSTEPS).response(front, torque)
    # equal, not close: the same operations on the same numbers (module docstring)
    assert model_angle.tolist() == angle.tolist()
    assert model_torque.tolist() == delivered.tolist()
    # the commands beyond the travel were clamped to it, and reached
    assert np.abs(angle).max() > PARAMS.front_steer_max - 1e-6
    assert np.abs(delivered).max() <= PARAMS.motor_torque_max


def test_model_steps_as_its_response():
    front, torque, _, _ = _drive(n=100)
    model = ActuatorModel(PARAMS, DT, SUBSTEPS)
    angle, tq = model.response(front, torque)
    for k in range(100):
        model.step(front[k], torque[k])
    assert model.front_angle == angle[-1] and model.torques.tolist() == tq[-1].tolist()


def test_a_fault_shows_only_on_its_actuator_from_its_onset():
    onset_k = 300
    fault = FaultSpec(kind='motor_dead', target='rear_left', magnitude=0.0, onset_s=onset_k * SUBSTEPS * DT)
    front, torque, angle, delivered = _drive(faults=(fault,))
    model_angle, model_torque = ActuatorModel(PARAMS, DT, SUBSTEPS).response(front, torque)
    assert model_angle.tolist() == angle.tolist()
    others = [0, 1, 3]
    assert model_torque[:, others].tolist() == delivered[:, others].tolist()
    assert model_torque[:onset_k, 2].tolist() == delivered[:onset_k, 2].tolist()
    # a dead motor delivers 0 N m: the deviation is the healthy torque itself
    assert np.all(delivered[onset_k:, 2] == 0.0)
    assert np.abs(model_torque[onset_k:, 2]).max() > 100.0
