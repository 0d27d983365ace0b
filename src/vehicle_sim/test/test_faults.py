"""Each fault kind changes the plant as specified, from its onset step and not before.

Onset rule (vehicle_sim.plant.Plant): step k (t_k = k*dt to t_k + dt) is faulty when
onset_s <= t_k < end_s. docs/equations.md 1.10 (seed 000 cases), 2.8 (seed 001), 4.3 item 5.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from ftc_common.vehicle import load_vehicle_params
from ftc_common.wheels import INDEX
from vehicle_sim._kernel import S_DR
from vehicle_sim.faults import FAULT_KINDS, FaultSpec
from vehicle_sim.plant import Plant, PlantInputs, PlantTruth

PARAMS = load_vehicle_params()
ONSET = 0.5035  # inside a control period: the first faulty step starts at t = 0.504 s
FIRST_FAULTY_STEP = 504
TORQUE = np.array([60.0, 60.0, 60.0, 60.0])


def _run(faults: Sequence[FaultSpec], inputs: Callable[[float], PlantInputs], steps: int = 1500,
         speed0: float = 15.0) -> list[PlantTruth]:
    """Step by step (1 ms), truth after every step; truths[k] is the truth at t = (k+1)*dt."""
    plant = Plant(PARAMS, mu=1.0, speed0=speed0, faults=faults)
    truths = []
    for _ in range(steps):
        plant.advance(1, inputs(plant.t))
        truths.append(plant.truth())
    return truths


def _constant(**kwargs) -> Callable[[float], PlantInputs]:
    kwargs.setdefault("wheel_torque", TORQUE)
    return lambda t: PlantInputs(**kwargs)


def _same_until_onset(faulty: list[PlantTruth], healthy: list[PlantTruth], field: str) -> None:
    """Bit-equal up to t = 0.504 s (end of the last healthy step), different right after."""
    before = [getattr(tr, field) for tr in faulty[:FIRST_FAULTY_STEP]]
    assert before == [getattr(tr, field) for tr in healthy[:FIRST_FAULTY_STEP]]
    assert getattr(faulty[FIRST_FAULTY_STEP], field) != getattr(healthy[FIRST_FAULTY_STEP], field)


def test_every_fault_kind_is_covered_here():
    # Guard: a new kind in vehicle_sim.faults must get a test in this file.
    covered = {"front_steer_gain", "front_steer_efficiency", "steer_stuck", "steer_offset",
               "motor_loss", "motor_dead", "dynamic_input"}
    assert set(FAULT_KINDS) == covered


@pytest.mark.parametrize("kind, magnitude", [("front_steer_gain", 2.0),
                                             ("front_steer_efficiency", 0.5)])
def test_front_steer_command_scaling(kind, magnitude):
    cmd = 0.02
    faulty = _run([FaultSpec(kind, "front_steer", magnitude, ONSET)], _constant(front_steer=cmd))
    healthy = _run([], _constant(front_steer=cmd))
    _same_until_onset(faulty, healthy, "front_steer_angle")
    # truths[k] is evaluated at t = (k+1)*dt with the faults active then.
    assert faulty[FIRST_FAULTY_STEP - 2].front_steer_applied == cmd
    assert all(tr.front_steer_applied == magnitude * cmd for tr in faulty[FIRST_FAULTY_STEP - 1:])
    # The servo settles on the scaled command: 1 s after onset is 42 time constants of the
    # slower servo pole (-42 rad/s), so 1e-9 rad is rounding plus the RK4 error.
    assert faulty[-1].front_steer_angle == pytest.approx(magnitude * cmd, abs=1e-9)


def test_gain_and_efficiency_multiply():
    faults = [FaultSpec("front_steer_gain", "front_steer", 2.0, 0.0),
              FaultSpec("front_steer_efficiency", "front_steer", 0.25, 0.0)]
    truths = _run(faults, _constant(front_steer=0.02), steps=10)
    assert truths[-1].front_steer_applied == 0.5 * 0.02


def test_front_steer_stuck_freezes_angle_at_onset():
    def ramp(t: float) -> PlantInputs:
        return PlantInputs(front_steer=0.1 * t, wheel_torque=TORQUE)
    spec = FaultSpec("steer_stuck", "front_steer", 0.0, ONSET, end_s=1.0)
    faulty = _run([spec], ramp)
    healthy = _run([], ramp)
    _same_until_onset(faulty, healthy, "front_steer_angle")
    frozen = faulty[FIRST_FAULTY_STEP - 1].front_steer_angle  # angle at t = 0.504 s
    assert frozen == healthy[FIRST_FAULTY_STEP - 1].front_steer_angle and frozen > 0.04
    for tr in faulty[FIRST_FAULTY_STEP - 1:998]:  # truths at t in [0.504, 0.999]
        assert tr.front_steer_angle == frozen and tr.front_steer_rate == 0.0
    # After end_s the servo resumes: 0.5 s later it tracks the ramp again (lag 0.03 s ->
    # 0.1 rad/s * 0.035 s ~ 3.5 mrad behind; 5 mrad bound).
    assert faulty[-1].front_steer_angle == pytest.approx(0.1 * 1.5, abs=5e-3)


@pytest.mark.parametrize("torque_mode", [False, True])
def test_rear_steer_stuck_in_both_modes(torque_mode):
    def drive(t: float) -> PlantInputs:
        return PlantInputs(rear_steer=0.1 * t, rear_steer_torque=2.0, rear_torque_mode=torque_mode,
                           wheel_torque=TORQUE)
    faulty = _run([FaultSpec("steer_stuck", "rear_steer", 0.0, ONSET)], drive)
    healthy = _run([], drive)
    _same_until_onset(faulty, healthy, "rear_steer_angle")
    frozen = faulty[FIRST_FAULTY_STEP - 1].rear_steer_angle
    assert frozen != 0.0
    assert all(tr.rear_steer_angle == frozen for tr in faulty[FIRST_FAULTY_STEP:])
    assert healthy[-1].rear_steer_angle > frozen + 0.02  # the healthy axle kept moving


def test_front_steer_offset_adds_to_command():
    faulty = _run([FaultSpec("steer_offset", "front_steer", 0.03, ONSET)],
                  _constant(front_steer=0.01))
    healthy = _run([], _constant(front_steer=0.01))
    _same_until_onset(faulty, healthy, "front_steer_angle")
    assert faulty[-1].front_steer_applied == pytest.approx(0.04, abs=1e-15)  # 0.01 + 0.03
    assert faulty[-1].front_steer_angle == pytest.approx(0.04, abs=1e-9)  # settled, see above


def test_rear_steer_offset_angle_mode_adds_to_command():
    faulty = _run([FaultSpec("steer_offset", "rear_steer", -0.02, ONSET)],
                  _constant(rear_steer=0.01))
    assert faulty[-1].rear_steer_applied == pytest.approx(-0.01, abs=1e-15)  # rounding
    assert faulty[-1].rear_steer_angle == pytest.approx(-0.01, abs=1e-9)  # settled, as front


def test_rear_steer_offset_torque_mode_shifts_the_linkage():
    # No angle command exists in torque mode: the road wheel sits at actuator angle + offset.
    inputs = _constant(rear_steer_torque=0.0, rear_torque_mode=True)
    plant = Plant(PARAMS, mu=1.0, speed0=15.0,
                  faults=[FaultSpec("steer_offset", "rear_steer", 0.02, ONSET)])
    plant.advance(FIRST_FAULTY_STEP, inputs(0.0))
    assert plant.truth().rear_steer_angle == 0.02  # truth at t = 0.504 s shows the offset
    plant.advance(1, inputs(0.0))
    assert plant.state[S_DR] == 0.0 and plant.truth().rear_steer_angle == 0.02


def test_motor_loss_scales_delivered_torque_of_one_wheel():
    wheel = INDEX["front_left"]
    faulty = _run([FaultSpec("motor_loss", "front_left", 0.4, ONSET)], _constant())
    healthy = _run([], _constant())
    # Delivered torque changes from the truth at t = 0.504 s on (faults active at t).
    for k in (FIRST_FAULTY_STEP - 2, FIRST_FAULTY_STEP - 1, 1200):
        expected = healthy[k].applied_torque.copy()
        if k >= FIRST_FAULTY_STEP - 1:
            expected[wheel] *= 0.4
        np.testing.assert_allclose(faulty[k].applied_torque, expected, rtol=1e-12)
    _same_until_onset(faulty, healthy, "vx")
    assert faulty[-1].vx < healthy[-1].vx


def test_motor_dead_gives_zero_torque_until_end():
    wheel = INDEX["rear_right"]
    spec = FaultSpec("motor_dead", "rear_right", 0.0, ONSET, end_s=1.0)
    faulty = _run([spec], _constant())
    healthy = _run([], _constant())
    _same_until_onset(faulty, healthy, "x")
    for tr in faulty[FIRST_FAULTY_STEP - 1:998]:  # truths at t in [0.504, 0.999]
        assert tr.applied_torque[wheel] == 0.0
        assert np.all(tr.applied_torque[[0, 1, 2]] > 0.0)
    # From t = 1.0 s the motor delivers its (healthy, lag-state) torque again.
    # (the lag state settled long ago: 60*exp(-1 s/0.02 s) is 1e-20 N m)
    assert faulty[999].applied_torque[wheel] == pytest.approx(60.0, rel=1e-9)
    # An unbalanced drive yaws the car: RR missing -> less CCW moment -> yaw rate < 0.
    assert faulty[997].yaw_rate < -1e-4


def test_dynamic_input_adds_a_sine_yaw_moment_and_lateral_force():
    amplitude, freq, lateral = 2000.0, 0.5, 500.0
    spec = FaultSpec("dynamic_input", "body", amplitude, ONSET, end_s=1.4, frequency_hz=freq,
                     lateral_force_n=lateral)
    faulty = _run([spec], _constant())
    healthy = _run([], _constant())
    _same_until_onset(faulty, healthy, "yaw_rate")
    for k, tr in enumerate(faulty):
        t = (k + 1) * 1e-3
        wave = math.sin(2 * math.pi * freq * (t - ONSET)) if ONSET <= t < 1.4 else 0.0
        # Same formula evaluated in the kernel: rounding only (1e-9 of a 2000 N m amplitude).
        assert tr.yaw_moment_disturbance == pytest.approx(amplitude * wave, abs=1e-9)
        assert tr.lateral_force_disturbance == pytest.approx(lateral * wave, abs=1e-9)
    # Straight run: before onset no yaw at all; 10 ms after, r ~ M/Iz * integral(sin) > 0.
    assert all(tr.yaw_rate == 0.0 for tr in faulty[:FIRST_FAULTY_STEP])
    assert faulty[FIRST_FAULTY_STEP + 10].yaw_rate > 0.0
    # The lateral force shows in ay at once (tyres have not built up force yet, 2 ms in):
    # ay = F*sin(.)/m within 5 % (the tyre response after 2 ms is < 1 % of F).
    tr = faulty[FIRST_FAULTY_STEP + 1]
    assert tr.ay == pytest.approx(tr.lateral_force_disturbance / PARAMS.m, rel=0.05)


def test_fault_added_at_run_time_and_active_faults():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    plant.advance(100, PlantInputs(front_steer=0.01))
    late = FaultSpec("front_steer_gain", "front_steer", 2.0, onset_s=0.05)  # onset in the past
    future = FaultSpec("motor_dead", "front_right", 0.0, onset_s=0.3, end_s=0.4)
    plant.add_fault(late)
    plant.add_fault(future)
    assert plant.active_faults() == [late]
    assert plant.active_faults(0.35) == [late, future]
    assert plant.active_faults(0.4) == [late]
    assert plant.faults == [late, future]
    # The late fault acts from the next step on.
    plant.advance(1, PlantInputs(front_steer=0.01))
    assert plant.truth().front_steer_applied == 0.02


def test_fault_does_not_change_the_plant_before_onset():
    # Whole state, bit for bit, at t = 0.504 s (first faulty step not yet taken).
    specs = [FaultSpec("front_steer_gain", "front_steer", 3.0, ONSET),
             FaultSpec("motor_dead", "front_left", 0.0, ONSET),
             FaultSpec("dynamic_input", "body", 5000.0, ONSET, frequency_hz=2.0)]
    faulty = Plant(PARAMS, mu=1.0, speed0=10.0, faults=specs)
    healthy = Plant(PARAMS, mu=1.0, speed0=10.0)
    for plant in (faulty, healthy):
        plant.advance(FIRST_FAULTY_STEP, PlantInputs(front_steer=0.01, wheel_torque=TORQUE))
    assert np.array_equal(faulty.state, healthy.state)
    for plant in (faulty, healthy):
        plant.advance(1, PlantInputs(front_steer=0.01, wheel_torque=TORQUE))
    assert not np.array_equal(faulty.state, healthy.state)


def test_onset_on_the_step_grid_acts_from_that_step():
    # onset 0.25 s = step 250 exactly: the step starting at t = 0.25 s is the first faulty one.
    plant = Plant(PARAMS, mu=1.0, speed0=10.0,
                  faults=[FaultSpec("motor_dead", "front_left", 0.0, onset_s=0.25)])
    plant.advance(249, PlantInputs(wheel_torque=TORQUE))
    assert plant.truth().applied_torque[INDEX["front_left"]] > 0.0  # t = 0.249 s
    plant.advance(1, PlantInputs(wheel_torque=TORQUE))
    assert plant.t == 0.25 and plant.truth().applied_torque[INDEX["front_left"]] == 0.0


@pytest.mark.parametrize("field, value", [
    ("magnitude", math.nan), ("magnitude", math.inf), ("magnitude", -math.inf),
    ("frequency_hz", math.nan), ("frequency_hz", math.inf), ("lateral_force_n", math.nan),
    ("onset_s", math.nan), ("onset_s", math.inf), ("end_s", math.nan), ("end_s", math.inf),
    ("magnitude", "2"), ("frequency_hz", None),
])
def test_non_finite_numbers_are_refused_naming_the_field(field, value):
    """Each number (and end_s) must be a finite number before any range test: NaN compares
    False with every bound, and an infinite time would read as "for ever"."""
    values = dict(kind="dynamic_input", target="body", magnitude=1000.0, onset_s=1.0,
                  frequency_hz=0.5, lateral_force_n=0.0, end_s=2.0)
    values[field] = value
    with pytest.raises(ValueError) as err:
        FaultSpec(**values)
    assert str(err.value).startswith(f"{field} must be a finite number"), str(err.value)
    assert "\n" not in str(err.value)
