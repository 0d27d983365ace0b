"""Tests of the path tracker (ftc_controller.path_tracker, the PATH_TRACKER stage): the
path-relative errors from odometry and a published path (docs/equations.md 1.3, 1.12)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ftc_common.paths import make_path
from ftc_common.reference_path import fill_path_message, poses_of_path
from ftc_common.validation import InvalidInput
from ftc_controller.path_tracker import PathTracker, ground_speed
from ftc_controller.stages import PATH_TRACKER


def _pose() -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(stamp=None, frame_id=""),
                           pose=SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0, z=0.0),
                                                orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)))


def route(path) -> SimpleNamespace:
    msg = SimpleNamespace(header=SimpleNamespace(stamp=0, frame_id=""), poses=[])
    return fill_path_message(msg, poses_of_path(path), _pose)


def odom(x: float, y: float, heading: float, vx: float = 20.0, vy: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(
        pose=SimpleNamespace(pose=SimpleNamespace(
            position=SimpleNamespace(x=x, y=y, z=0.0),
            orientation=SimpleNamespace(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2)))),
        twist=SimpleNamespace(twist=SimpleNamespace(linear=SimpleNamespace(x=vx, y=vy, z=0.0),
                                                    angular=SimpleNamespace(x=0.0, y=0.0, z=0.0))))


def step(tracker, p, msg_route, o):
    return PATH_TRACKER.step(tracker, p, {"odom": o, "route": msg_route})["path"]


def test_sign_conventions_of_the_measurement() -> None:
    """Left of a straight path along +x and pointing left of it: e > 0, psi > 0 (docs 0)."""
    tracker = PATH_TRACKER.build({"reference_speed": 15.0})
    m = step(tracker, {}, route(make_path("straight")), odom(10.0, 0.3, 0.05, vx=14.0, vy=0.5))
    assert m["lateral_offset"] == pytest.approx(0.3, abs=1e-12)
    assert m["heading_error"] == pytest.approx(0.05, abs=1e-12)
    assert m["arc_length"] == pytest.approx(10.0, abs=1e-9) and m["curvature"] == 0.0
    assert m["reference_speed"] == 15.0
    # ground speed |v| (what the simulator's speed sensor reports), forward positive
    assert m["longitudinal_speed"] == pytest.approx(math.hypot(14.0, 0.5), abs=1e-12)
    assert ground_speed(-3.0, 4.0) == pytest.approx(-5.0)


def test_the_tracker_equals_the_simulators_projection_of_the_sensed_pose() -> None:
    """Same noisy poses, the scenario's exact path vs the path rebuilt from its poses: on a
    circle (exact rebuild) the errors agree to 1e-9 m / rad over the run."""
    from vehicle_sim import sim_io
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario("steady_state_circle"))
    tracker = PATH_TRACKER.build({"reference_speed": sim.scenario.speed})
    msg_route = route(sim.path)
    inputs = PlantInputs(front_steer=0.02)
    worst = 0.0
    for _ in range(300):
        out = sim.outputs()
        o = sim_io.fill_sensed_odometry(odom(0.0, 0.0, 0.0), out.measurement)
        m = step(tracker, {}, msg_route, o)
        worst = max(worst, abs(m["lateral_offset"] - out.sensed.lateral_offset),
                    abs(m["heading_error"] - out.sensed.heading_error),
                    abs(m["arc_length"] - out.sensed.s), abs(m["curvature"] - out.sensed.curvature),
                    abs(m["longitudinal_speed"] - out.measurement.speed))
        sim.step(inputs)
    assert worst < 1e-9


def test_a_closed_path_is_tracked_from_its_start_not_its_far_end() -> None:
    """A full circle ends where it starts: the first projection is at s = 0 (not 2 pi R, from
    where the tracked s would run onto the straight extension) and s grows with the drive."""
    path = make_path("circle", {"radius_m": 20.0, "turns": 1.0})
    tracker = PathTracker(10.0)
    tracker.use(route(path))
    x, y, h = path.pose_at(0.0)
    first = tracker.track(x, y - 0.05, h)
    assert abs(first.s) < 1e-6
    for s in np.linspace(1.0, path.length - 1.0, 50):
        x, y, h = path.pose_at(s)
        assert tracker.track(x, y, h).s == pytest.approx(s, abs=1e-6)
    assert not tracker.past_end


def test_past_the_end_is_said_once_and_a_new_path_restarts_at_its_start() -> None:
    path = make_path("straight", {"length_m": 50.0})
    tracker = PATH_TRACKER.build({"reference_speed": 10.0})
    msg = route(path)
    step(tracker, {}, msg, odom(45.0, 0.0, 0.0))
    assert PATH_TRACKER.report(tracker) is None
    m = step(tracker, {}, msg, odom(52.0, 0.1, 0.0))
    # beyond the end: measured to the end tangent's straight extension
    assert m["arc_length"] == pytest.approx(52.0) and m["lateral_offset"] == pytest.approx(0.1)
    report = PATH_TRACKER.report(tracker)
    assert report is not None and "past the end of the reference path" in report.event
    assert "50.00 m" in report.event
    longer = route(make_path("straight", {"length_m": 200.0}))
    m = step(tracker, {}, longer, odom(60.0, 0.0, 0.0))
    assert m["arc_length"] == pytest.approx(60.0) and PATH_TRACKER.report(tracker) is None


def test_a_bad_path_or_a_non_finite_pose_is_invalid_input() -> None:
    tracker = PATH_TRACKER.build({"reference_speed": 10.0})
    bad = route(make_path("straight"))
    for pose in bad.poses:                     # every pose pointing backwards
        pose.pose.orientation.z, pose.pose.orientation.w = 1.0, 0.0
    with pytest.raises(InvalidInput, match="reference path: pose 0 .* reversed"):
        step(tracker, {}, bad, odom(1.0, 0.0, 0.0))
    with pytest.raises(InvalidInput):
        step(tracker, {}, route(make_path("straight")), odom(math.nan, 0.0, 0.0))
