"""The command gate (ftc_controller.command_gate): identity while commands come, the safe
command after ``missing_periods`` silent periods, recovery after ``recover_periods``."""
from __future__ import annotations

import pytest

from ftc_controller.command_gate import CommandGate, GateParams

PERIOD_NS = 10_000_000
REQUIRED = ("front_steer", "wheel_torques")


def gate(**kw) -> CommandGate:
    return CommandGate(GateParams(**kw), REQUIRED, 0.01, heartbeats=("observer", "smc_controller"),
                       motor_torque_max=400.0)


def answer(g: CommandGate, k: int, steer=0.02, torques=(100.0, 110.0, 90.0, 95.0)) -> list[bool]:
    stamp = k * PERIOD_NS
    g.heartbeat("observer", stamp)
    g.heartbeat("smc_controller", stamp)
    return [g.command("front_steer", stamp, ("steer", steer)), g.command("wheel_torques", stamp, torques)]


def test_commands_that_come_pass_unchanged_and_nothing_is_added():
    g = gate()
    for k in range(50):
        d = g.tick(k * PERIOD_NS, 20.0)
        assert d.safe == {} and d.event == ""
        assert answer(g, k) == [True, True]
    assert not g.safe and g.safe_periods == 0


def test_late_commands_within_the_limit_do_not_trip_it():
    g = gate(missing_periods=3)
    for k in range(10):
        g.tick(k * PERIOD_NS, 20.0)
        answer(g, k)
    # periods 10 and 11 answered late (after two more ticks): 2 < 3 missing periods
    for k in (10, 11, 12):
        assert g.tick(k * PERIOD_NS, 20.0).safe == {}
    answer(g, 10)
    answer(g, 11)
    answer(g, 12)
    assert g.tick(13 * PERIOD_NS, 20.0).safe == {} and not g.safe


def test_silence_for_n_periods_gives_the_safe_command_naming_the_silent_node():
    g = gate(missing_periods=3, brake_torque_nm=-150.0, brake_ramp_nm_s=600.0)
    for k in range(10):
        g.tick(k * PERIOD_NS, 20.0)
        answer(g, k)
    g.heartbeat("observer", 12 * PERIOD_NS)     # the observer still talks; the SMC is silent
    # commands of t_10, t_11, t_12 missing: tripped at the tick of t_13, not before
    for k in (10, 11, 12):
        assert g.tick(k * PERIOD_NS, 20.0).safe == {}
    d = g.tick(13 * PERIOD_NS, 20.0)
    assert d.entered_safe and g.safe
    assert "no front_steer, wheel_torques command for 3 periods" in d.event
    assert "silent: smc_controller (last output t=0.090 s)" in d.event and "observer (" not in d.event
    # steering held at the last command; torques ramp from the last towards -150 N m by
    # 600 N m/s * 10 ms = 6 N m per period
    assert d.safe["front_steer"] == ("steer", 0.02)
    assert d.safe["wheel_torques"] == pytest.approx((94.0, 104.0, 84.0, 89.0))
    torques = d.safe["wheel_torques"]
    for k in range(14, 200):
        torques = g.tick(k * PERIOD_NS, 20.0).safe["wheel_torques"]
    assert torques == pytest.approx((-150.0,) * 4)   # reached and held, never beyond
    assert g.safe_periods == 200 - 13


def test_the_safe_torque_ramps_to_zero_below_the_stop_speed():
    g = gate(missing_periods=1, brake_ramp_nm_s=1.0e5, stop_speed_m_s=0.5)
    g.tick(0, 20.0)
    answer(g, 0)
    g.tick(PERIOD_NS, 20.0)
    d = g.tick(2 * PERIOD_NS, 20.0)
    assert d.safe["wheel_torques"] == pytest.approx((-150.0,) * 4)
    d = g.tick(3 * PERIOD_NS, 0.3)          # stopped: no torque that would reverse the car
    assert d.safe["wheel_torques"] == pytest.approx((0.0,) * 4)


def test_commands_never_seen_count_from_the_first_tick():
    g = gate(missing_periods=3)
    for k in range(3):
        assert g.tick(k * PERIOD_NS, 20.0).safe == {}
    d = g.tick(3 * PERIOD_NS, 20.0)
    assert d.entered_safe and "silent: observer (last output never), smc_controller" in d.event
    # no steering command to hold: straight ahead (None: the node's zero command); the torques
    # ramp from zero
    assert d.safe["front_steer"] is None and d.safe["wheel_torques"] == pytest.approx((-6.0,) * 4)


def test_in_safe_mode_commands_are_held_back_until_on_time_for_recover_periods():
    g = gate(missing_periods=2, recover_periods=5)
    g.tick(0, 20.0)
    answer(g, 0)
    g.tick(PERIOD_NS, 20.0)
    g.tick(2 * PERIOD_NS, 20.0)
    assert g.tick(3 * PERIOD_NS, 20.0).entered_safe
    for k in range(3, 8):
        assert answer(g, k) == [False, False]          # not passed on in safe mode
        d = g.tick((k + 1) * PERIOD_NS, 20.0)
        assert not d.left_safe or k == 7
    assert d.left_safe and not g.safe and "on time again for 5 periods" in d.event
    assert d.safe == {}
    assert answer(g, 8) == [True, True]


def test_an_older_command_is_not_passed_on_after_a_newer_one():
    g = gate()
    g.tick(0, 20.0)
    assert g.command("front_steer", 2 * PERIOD_NS, ("steer", 0.1))
    assert not g.command("front_steer", PERIOD_NS, ("steer", 0.0))


def test_a_braking_torque_beyond_the_motors_is_refused():
    with pytest.raises(ValueError, match="exceeds the motors' limit 400"):
        CommandGate(GateParams(brake_torque_nm=-500.0), REQUIRED, 0.01, motor_torque_max=400.0)
    with pytest.raises(ValueError, match="at least one required command"):
        CommandGate(GateParams(), (), 0.01)
