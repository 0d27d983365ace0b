"""Issue 10 item 3: the command gate on a live in-process graph. A controller that falls
silent gets the vehicle a safe command after the gate's ``missing_periods`` (3), and the
gate names it; while commands come the vehicle gets exactly the controllers' numbers."""
from __future__ import annotations

import pytest

from ftc_common import topics
from ftc_controller.smc_node import SmcNode

CIRCLE = "steady_state_circle"
SILENT_FROM_NS = 200_000_000      # the SMC stops answering at t = 0.2 s


class SmcThatDies(SmcNode):
    """The seed-000 SMC, silent from t = 0.2 s on (as if its process hung)."""

    def _on_input(self, key, msg) -> None:
        if msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec < SILENT_FROM_NS:
            super()._on_input(key, msg)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_a_silent_controller_gets_the_vehicle_the_safe_command(ftc_graph):
    graph = ftc_graph(CIRCLE, "passive_ftc", replace={"smc_controller": SmcThatDies}, history=1000)
    # the simulator's wait for a missing command (wall time): the three missing periods cost
    # it each; the gate's safe commands must come within it, which 0.05 s did not always give
    # them on a loaded 2-core machine (11 timeouts seen in a full suite), 0.4 s does
    graph.sim.command_timeout_s = 0.4
    gate = graph.nodes["command_gate"]
    graph.step(19)                            # t = 0.19 s: the last answered period
    # identity while the commands come: the same numbers on the vehicle's topics
    for ctrl, vehicle in topics.GATED.items():
        if ctrl == topics.REAR_STEER_CMD:
            continue
        mine = {stamp_ns(m): m for m in graph.messages(vehicle)}
        for m in graph.messages(ctrl):
            assert stamp_ns(m) in mine, ctrl
            if ctrl == topics.FRONT_STEER_CMD:
                assert mine[stamp_ns(m)].angle == m.angle
            else:
                assert mine[stamp_ns(m)].torque == m.torque
    held_angle = graph.latest(topics.FRONT_STEER_CMD).angle
    last_torques = graph.latest(topics.WHEEL_TORQUE_CMD).torque
    graph.step(20)                            # t = 0.39 s
    # t = 0.20, 0.21, 0.22 s missing (each a simulator timeout), the safe command from the
    # sample of t = 0.23 s on, on time: no more timeouts
    assert graph.sim.counters["timeouts"] == 3
    assert gate.gate.safe and gate.gate.safe_periods == 17
    errors = [s for m in graph.messages(topics.DIAGNOSTICS) for s in m.status
              if s.hardware_id == "command_gate" and s.level == b"\x02"]
    assert errors, "no ERROR from the gate"
    said = errors[0].message
    assert "no front_steer, wheel_torques command for 3 periods at t=0.230 s" in said
    assert "silent: smc_controller (last output t=0.190 s), torque_allocator" in said
    assert "observer" not in said.split("silent:")[1].split(";")[0]     # it still answers
    safe = [m for m in graph.messages(topics.VEHICLE_WHEEL_TORQUE_CMD) if stamp_ns(m) >= 230_000_000]
    steer = [m for m in graph.messages(topics.VEHICLE_FRONT_STEER_CMD) if stamp_ns(m) >= 230_000_000]
    assert len(safe) == len(steer) == 17
    assert all(m.angle == held_angle for m in steer)                  # steering held
    # every wheel ramps from its last command towards -150 N m by 600 N m/s * 10 ms = 6 N m a
    # period (config/command_gate.yaml), so after 17 periods it is 102 N m lower (or at -150)
    first = safe[0].torque
    assert first.front_left == pytest.approx(max(last_torques.front_left - 6.0, -150.0))
    final = safe[-1].torque
    for wheel in ("front_left", "front_right", "rear_left", "rear_right"):
        assert getattr(final, wheel) == pytest.approx(max(getattr(last_torques, wheel) - 102.0, -150.0))
