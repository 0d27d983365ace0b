"""Plant physics, actuators and integration (vehicle_sim.plant, docs/equations.md 1.2, eq 29, 2.1)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftc_common.vehicle import G_ACC, VehicleParams, load_vehicle_params
from ftc_common.wheels import INDEX
from vehicle_sim import _kernel as K
from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import Plant, PlantInputs, inputs_finite, pack_params

PARAMS = load_vehicle_params()
CONTROL_STEPS = 10  # plant steps per 10 ms control period


def _hold_speed(plant: Plant, v_ref: float, k_v: float = 1.0) -> np.ndarray:
    """Wheel torques of a simple speed hold: m*k_v*(v_ref - vx) + resistances, split by load.

    The load-proportional split is eq 30 (docs/equations.md 1.8): every tyre uses the same share
    of its friction, so the limit test measures the tyres, not a wasteful split.
    """
    p = plant.params
    truth = plant.truth()
    force = p.m * k_v * (v_ref - truth.vx) + p.f_r * p.m * G_ACC + 4.0 * p.f_i * v_ref / p.r ** 2
    return p.r * force * truth.Fz / truth.Fz.sum()


def _hold_speed_no_yaw_moment(plant: Plant, v_ref: float, k_v: float = 5.0) -> np.ndarray:
    """Speed hold giving every wheel the same net drive force m*k_v*(v_ref - vx)/4.

    Each motor also covers its own wheel's rolling resistance f_r*Fz_i and viscous loss
    f_i*omega_i, so the longitudinal forces add no yaw moment (no direct yaw control) and
    the steady-state yaw rate is the tyres' lateral response alone.
    """
    p = plant.params
    truth = plant.truth()
    force = p.m * k_v * (v_ref - truth.vx) / 4.0
    return p.r * (force + p.f_r * truth.Fz) + p.f_i * truth.wheel_speed


def _steady_yaw_gain(params: VehicleParams, mu: float, v_ref: float, ay_target: float
                     ) -> tuple[float, float]:
    """(simulated r/delta_f, single-track r/delta_f at the simulated vx) after 8 s."""
    k_us = params.understeer_gradient
    delta = ay_target / v_ref / (v_ref / (params.l + k_us * v_ref ** 2))
    plant = Plant(params, mu=mu, speed0=v_ref)
    samples = []
    for k in range(800):
        torque = _hold_speed_no_yaw_moment(plant, v_ref)
        plant.advance(CONTROL_STEPS, PlantInputs(front_steer=delta, wheel_torque=torque))
        if k >= 700:  # last second: yaw mode (eig ~ -5 rad/s at 15 m/s) has long settled
            truth = plant.truth()
            samples.append((truth.yaw_rate, truth.vx))
    yaw_rate, vx = np.mean(samples, axis=0)
    return yaw_rate / delta, vx / (params.l + k_us * vx ** 2)


def test_linear_range_yaw_gain_matches_single_track():
    # 15 m/s, ay = 0.1 g, mu = 1. The 5 % tolerance (the brief's) covers what the single-track
    # formula leaves out, mainly the brush tyre's curvature at 10 % friction use, which
    # softens both axles by ~3 % and so makes the car a little more oversteering (measured
    # +0.9 %; +2.0 % at 20 m/s, nearer the 32.9 m/s critical speed).
    gain, single_track = _steady_yaw_gain(PARAMS, 1.0, 15.0, 0.1 * G_ACC)
    assert gain == pytest.approx(single_track, rel=0.05)
    # Oversteer sign (tyre_factor 1): the gain exceeds the kinematic vx/l by 26 % at 15 m/s,
    # far outside the 5 % band, so an understeering plant fails here.
    assert gain > 1.15 * 15.0 / PARAMS.l


def test_small_slip_equals_single_track_model():
    # At ay = 0.01 m/s^2 (0.1 % friction use) the two-track plant must reduce to eqs 6-7 with
    # Table 1 axle stiffnesses; 0.5 % leaves room for the speed-hold residual but catches a
    # per-tyre stiffness off by 2 % or more (the gain's sensitivity to K_us is ~0.3 here).
    gain, single_track = _steady_yaw_gain(PARAMS, 1.0, 15.0, 0.01)
    assert gain == pytest.approx(single_track, rel=0.005)


@pytest.mark.parametrize("mu", [0.5, 1.0])
def test_lateral_acceleration_saturates_near_mu_g(mu):
    # Steer ramp 0.02 rad/s at 15 m/s with a speed hold: |ay| must reach [0.85, 1.05]*mu*g
    # (brief) and no tyre may exceed its friction circle (Fiala, |F| <= mu*Fz; 1e-9 relative
    # is rounding).
    plant = Plant(PARAMS, mu=mu, speed0=15.0)
    peak = 0.0
    for k in range(1000):
        plant.advance(CONTROL_STEPS, PlantInputs(front_steer=0.0002 * k,
                                                 wheel_torque=_hold_speed(plant, 15.0)))
        truth = plant.truth()
        peak = max(peak, abs(truth.ay))
        assert np.all(np.hypot(truth.Fx, truth.Fy) <= mu * truth.Fz * (1.0 + 1e-9))
    assert 0.85 * mu * G_ACC <= peak <= 1.05 * mu * G_ACC


def test_vertical_loads_sum_to_weight_while_cornering_and_accelerating():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    weight = PARAMS.m * G_ACC
    for k in range(300):
        torque = np.full(4, 300.0 if k < 150 else -300.0)
        plant.advance(CONTROL_STEPS, PlantInputs(front_steer=0.1, wheel_torque=torque))
        fz = plant.truth().Fz
        assert abs(fz.sum() - weight) <= 1e-9 * weight  # brief: 1e-9 relative (rounding only)
        assert np.all(fz > 0.0)


def test_wheel_loads_follow_eq29():
    p = pack_params(PARAMS, 1.0)
    ax, ay = 2.0, 3.0
    fz = np.empty(4)
    K.wheel_loads(p, ax, ay, fz)
    m, h, wheelbase, lf, lr, b = PARAMS.m, PARAMS.h, PARAMS.l, PARAMS.lf, PARAMS.lr, PARAMS.bf
    # Eq 29 as printed in docs/equations.md 1.8 (seed 000 numbering 1 FR, 2 FL, 3 RL, 4 RR).
    fz1 = lr * (m * G_ACC / (2 * wheelbase) + m * ay * h / (2 * b * wheelbase)) - m * ax * h / (2 * wheelbase)
    fz2 = lr * (m * G_ACC / (2 * wheelbase) - m * ay * h / (2 * b * wheelbase)) - m * ax * h / (2 * wheelbase)
    fz3 = lf * (m * G_ACC / (2 * wheelbase) - m * ay * h / (2 * b * wheelbase)) + m * ax * h / (2 * wheelbase)
    fz4 = lf * (m * G_ACC / (2 * wheelbase) + m * ay * h / (2 * b * wheelbase)) + m * ax * h / (2 * wheelbase)
    expected = np.empty(4)
    expected[[INDEX["front_right"], INDEX["front_left"], INDEX["rear_left"],
              INDEX["rear_right"]]] = [fz1, fz2, fz3, fz4]
    np.testing.assert_allclose(fz, expected, rtol=1e-12)  # same formula, rounding only


@pytest.mark.parametrize("ax, ay", [(30.0, 0.0), (-30.0, 25.0), (0.0, -40.0), (50.0, 50.0)])
def test_wheel_loads_clamp_keeps_weight_and_positive_loads(ax, ay):
    # Accelerations far beyond wheel lift: every load stays >= the clamp, the sum stays m*g.
    p = pack_params(PARAMS, 1.0)
    fz = np.empty(4)
    K.wheel_loads(p, ax, ay, fz)
    assert np.all(fz >= p[K.P_FZMIN] * (1.0 - 1e-12))
    assert fz.sum() == pytest.approx(PARAMS.m * G_ACC, rel=1e-9)


def test_zero_input_keeps_a_straight_line():
    # Exact left/right symmetry: no lateral force can appear, so Y and heading stay 0 to
    # rounding (1e-9 m, 1e-12 rad); the car coasts down from its rolling resistance.
    plant = Plant(PARAMS, mu=0.8, speed0=20.0, heading0=0.0)
    for _ in range(500):
        plant.advance(CONTROL_STEPS, PlantInputs())
        truth = plant.truth()
        assert abs(truth.y) < 1e-9 and abs(truth.heading) < 1e-12 and abs(truth.yaw_rate) < 1e-12
    # Coasting losses f_r*m*g + 4*f_i*omega/r = 384 N -> about -0.45 m/s^2 with wheel inertia.
    assert 90.0 < truth.x < 97.0 and 17.0 < truth.vx < 19.0


def test_straight_line_in_any_heading():
    # Same run rotated by heading0 = 1 rad: the track stays on the line through the start.
    plant = Plant(PARAMS, mu=0.8, x0=5.0, y0=-3.0, heading0=1.0, speed0=20.0)
    plant.advance(3000, PlantInputs())
    truth = plant.truth()
    along = math.hypot(truth.x - 5.0, truth.y + 3.0)
    assert math.atan2(truth.y + 3.0, truth.x - 5.0) == pytest.approx(1.0, abs=1e-12)
    assert truth.heading == pytest.approx(1.0, abs=1e-12) and 55.0 < along < 60.0


def _chunked_run(chunk: int) -> tuple[np.ndarray, list[float]]:
    fault = FaultSpec("motor_loss", "rear_right", 0.3, onset_s=0.5035)
    plant = Plant(PARAMS, mu=0.9, speed0=12.0, faults=[fault])
    ays = []
    for period in range(200):  # 2 s of 10 ms control periods with changing commands
        inputs = PlantInputs(front_steer=0.05 * math.sin(0.1 * period),
                             rear_steer=0.01 * math.cos(0.07 * period),
                             wheel_torque=np.array([50.0, 80.0, 20.0, 60.0]) * (period % 3))
        for _ in range(CONTROL_STEPS // chunk):
            plant.advance(chunk, inputs)
        ays.append(plant.truth().ay)
    return plant.state, ays


def test_result_does_not_depend_on_chunking():
    # 200 x 10 steps vs 2000 x 1 step, with a fault onset inside a control period: bit equal.
    state_10, ay_10 = _chunked_run(10)
    state_1, ay_1 = _chunked_run(1)
    assert np.array_equal(state_10, state_1)
    assert ay_10 == ay_1


@pytest.mark.parametrize("bad", [
    PlantInputs(front_steer=math.nan),
    PlantInputs(rear_steer=math.inf),
    PlantInputs(rear_steer_torque=-math.inf),
    PlantInputs(wheel_torque=np.array([0.0, math.nan, 0.0, 0.0])),
    PlantInputs(wheel_torque=np.zeros(3)),
])
def test_non_finite_input_is_refused(bad):
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    plant.advance(5, PlantInputs(front_steer=0.01))
    before, t_before = plant.state, plant.t
    assert not inputs_finite(bad)
    with pytest.raises(ValueError, match="non-finite"):
        plant.advance(10, bad)
    assert np.array_equal(plant.state, before) and plant.t == t_before


def test_inputs_finite_accepts_normal_inputs():
    assert inputs_finite(PlantInputs(front_steer=0.1, wheel_torque=np.ones(4)))


def test_left_steer_turns_left():
    # ISO: delta_f > 0 -> Fy > 0 -> yaw rate > 0, ay > 0, Y grows (docs/equations.md section 0).
    plant = Plant(PARAMS, mu=1.0, speed0=15.0)
    plant.advance(2000, PlantInputs(front_steer=0.02))
    truth = plant.truth()
    assert truth.yaw_rate > 0.1 and truth.ay > 1.0 and truth.y > 1.0 and truth.heading > 0.1
    assert np.all(truth.Fy > 0.0)
    # Lateral transfer of eq 29 loads the right (outer) wheels in a left turn.
    assert truth.Fz[INDEX["front_right"]] > truth.Fz[INDEX["front_left"]]
    assert truth.Fz[INDEX["rear_right"]] > truth.Fz[INDEX["rear_left"]]


def test_in_phase_rear_steer_lowers_yaw_rate():
    # ISO rear angle (left positive) in phase with the front cuts the yaw rate (4.2 item 1).
    def yaw_rate(rear: float) -> float:
        plant = Plant(PARAMS, mu=1.0, speed0=15.0)
        plant.advance(3000, PlantInputs(front_steer=0.01, rear_steer=rear))
        return plant.truth().yaw_rate
    assert yaw_rate(0.005) < 0.7 * yaw_rate(0.0)


def test_right_wheel_drive_force_yaws_ccw():
    # docs/equations.md section 0 / eq 3': a forward force on a right-hand wheel gives a CCW moment.
    plant = Plant(PARAMS, mu=1.0, speed0=15.0)
    plant.advance(1000, PlantInputs(wheel_torque=np.array([0.0, 200.0, 0.0, 200.0])))
    truth = plant.truth()
    assert truth.yaw_rate > 0.01 and truth.ax > 0.0


def test_drive_torque_accelerates_as_newton_says():
    # 4 x 200 N m on a straight road: after the 20 ms motor lag and slip build-up the
    # acceleration must equal (4*T/r - resistances)/m; 2 % covers the wheel-inertia share
    # (4*J_w/r^2 = 67 kg, 8 % of m, is accounted for below) and rounding of the slip state.
    plant = Plant(PARAMS, mu=1.0, speed0=15.0)
    plant.advance(1000, PlantInputs(wheel_torque=np.full(4, 200.0)))
    truth = plant.truth()
    p = PARAMS
    drive = 4 * 200.0 / p.r
    losses = p.f_r * p.m * G_ACC + 4 * p.f_i * float(np.mean(truth.wheel_speed)) / p.r
    expected = (drive - losses) / (p.m + 4 * p.J_w / p.r ** 2)
    assert truth.ax == pytest.approx(expected, rel=0.02)


def test_front_servo_step_is_the_documented_lag():
    # Below the rate limit the servo is tau*tau_v*s^2 + tau*s + 1 (angle lag + velocity loop);
    # RK4 at 1 ms on poles of -42 and -158 rad/s is exact to ~1e-6 of the step (measured 8e-7),
    # so 1e-7 rad on a 0.01 rad step.
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    tau, tau_v = PARAMS.front_steer_tau, PARAMS.steer_velocity_tau
    disc = math.sqrt(tau * tau - 4 * tau * tau_v)
    s1, s2 = (-tau + disc) / (2 * tau * tau_v), (-tau - disc) / (2 * tau * tau_v)
    for _ in range(300):
        plant.advance(1, PlantInputs(front_steer=0.01))
        t = plant.t
        expected = 0.01 * (1 - (s2 * math.exp(s1 * t) - s1 * math.exp(s2 * t)) / (s2 - s1))
        assert plant.truth().front_steer_angle == pytest.approx(expected, abs=1e-7)


def test_front_servo_rate_and_angle_limits():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    rates = []
    for _ in range(1500):
        plant.advance(1, PlantInputs(front_steer=2.0))
        rates.append(plant.truth().front_steer_rate)
    truth = plant.truth()
    # The velocity loop approaches the limited rate from below (first order): no overshoot.
    assert max(rates) <= PARAMS.front_steer_rate_max * (1 + 1e-12)
    assert max(rates) > 0.99 * PARAMS.front_steer_rate_max  # and the limit is actually reached
    # At 1 rad/s the stop (0.6 rad) is reached by t ~ 0.65 s; the rest of the 1.5 s settles.
    assert truth.front_steer_angle == pytest.approx(PARAMS.front_steer_max, abs=1e-6)
    assert truth.front_steer_applied == PARAMS.front_steer_max


def test_rear_angle_mode_tracks_and_limits():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    plant.advance(500, PlantInputs(rear_steer=0.05))
    # 0.5 s = 21 time constants of the slower servo pole (-42 rad/s): settled well below 1e-6.
    assert plant.truth().rear_steer_angle == pytest.approx(0.05, abs=1e-6)
    plant.advance(2000, PlantInputs(rear_steer=-1.0))
    truth = plant.truth()
    assert truth.rear_steer_angle == pytest.approx(-PARAMS.rear_steer_max, abs=1e-6)
    assert truth.rear_steer_applied == -PARAMS.rear_steer_max


def test_rear_torque_mode_follows_seed001_eq4_and_hits_the_stop():
    # J_r*d_r_ddot = U_r - B_r*d_r_dot: rate -> U_r/B_r with time constant J_r/B_r = 0.05 s.
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    inputs = PlantInputs(rear_steer_torque=10.0, rear_torque_mode=True)
    plant.advance(100, inputs)
    truth = plant.truth()
    tau = PARAMS.J_r / PARAMS.B_r
    rate_ss = 10.0 / PARAMS.B_r
    expected_rate = rate_ss * (1 - math.exp(-0.1 / tau))
    expected_angle = rate_ss * (0.1 - tau * (1 - math.exp(-0.1 / tau)))
    assert truth.rear_steer_rate == pytest.approx(expected_rate, rel=1e-6)  # RK4, lambda*dt = 0.02
    assert truth.rear_steer_angle == pytest.approx(expected_angle, rel=1e-6)
    assert truth.rear_torque_mode and truth.rear_steer_torque_applied == 10.0
    assert math.isnan(truth.rear_steer_applied)
    plant.advance(1000, inputs)
    truth = plant.truth()
    assert truth.rear_steer_angle == PARAMS.rear_steer_max and truth.rear_steer_rate == 0.0
    # Torque limit of the steering actuator.
    plant.advance(1, PlantInputs(rear_steer_torque=-1e6, rear_torque_mode=True))
    assert plant.truth().rear_steer_torque_applied == -PARAMS.steer_torque_max


def test_motor_lag_and_torque_limit():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    tau = PARAMS.motor_tau
    plant.advance(20, PlantInputs(wheel_torque=np.array([100.0, -100.0, 1000.0, -1000.0])))
    applied = plant.truth().applied_torque
    lag = 1 - math.exp(-0.02 / tau)
    # First-order lag; RK4 on exp(-t/tau) errs (dt/tau)^5/120 = 2.6e-9 per step, 20 steps.
    np.testing.assert_allclose(applied, np.array([100.0, -100.0, 400.0, -400.0]) * lag, rtol=1e-7)


def test_truth_mirrors_state_layout():
    plant = Plant(PARAMS, mu=1.0, x0=1.0, y0=2.0, heading0=0.3, speed0=8.0)
    plant.advance(250, PlantInputs(front_steer=0.05, wheel_torque=np.full(4, 50.0)))
    s, truth = plant.state, plant.truth()
    assert (truth.x, truth.y, truth.vx, truth.vy, truth.yaw_rate) == (
        s[K.S_X], s[K.S_Y], s[K.S_VX], s[K.S_VY], s[K.S_R])
    assert truth.heading == pytest.approx(s[K.S_PSI], abs=1e-15)  # wrap of an angle < pi
    assert np.array_equal(truth.wheel_speed, s[K.S_OMEGA:K.S_OMEGA + 4])
    assert truth.sideslip == math.atan2(s[K.S_VY], s[K.S_VX])
    assert plant.t == pytest.approx(0.25, abs=1e-15) and plant.step_count == 250  # 250*dt


def test_heading_is_wrapped_in_truth_only():
    plant = Plant(PARAMS, mu=1.0, heading0=3.1, speed0=10.0)
    plant.advance(2000, PlantInputs(front_steer=0.05))
    assert plant.state[K.S_PSI] > math.pi
    assert -math.pi <= plant.truth().heading < math.pi


def test_start_from_rest_without_input_stays_at_rest():
    plant = Plant(PARAMS, mu=1.0)
    plant.advance(1000, PlantInputs())
    assert np.all(plant.state == 0.0)


@pytest.mark.parametrize("kwargs", [{"mu": 0.0}, {"mu": math.nan}, {"dt": 0.0}, {"dt": 0.1},
                                    {"speed0": math.inf}])
def test_constructor_validates(kwargs):
    args = {"mu": 1.0} | kwargs
    with pytest.raises(ValueError):
        Plant(PARAMS, **args)
