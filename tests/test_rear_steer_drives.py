"""The drives that crashed the rear-steer controller with ZeroDivisionError (issue 13 item 4),
run headless through the configurations' own stages: the shipped fault-free circle with the
campaign's sensor noise, and a stuck front steer driving the heading error past 60 deg while
the rear steering is active. Unit tests of the guarded routines are in
src/ftc_controller/test/test_rear_steer_singularities.py."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftc_controller.rear_steer import RearSteerController, RearSteerOutput


def finite_output(out: RearSteerOutput) -> bool:
    """Every number of a rear-steer output is finite."""
    return all(np.isfinite(v) for v in (
        out.reference_angle, out.reference_rate, out.reference_acceleration,
        out.actuator_torque, out.desired_angle, out.e1, out.e1_dot, out.z1, out.z2, out.phi12,
        out.lyapunov))


def _noisy(scenario_name: str, seed: int, **changes):
    from ftc_tools.campaign import load_campaign
    from vehicle_sim.scenario import FrozenDict, load_scenario
    base = load_scenario(scenario_name)
    return dataclasses.replace(base, sensor_overrides=FrozenDict(dict(load_campaign().sensors)),
                               seed=seed, **changes)


def _recorded(monkeypatch) -> list[RearSteerOutput]:
    """Every RearSteerOutput of the next runs (the stage calls RearSteerController.step)."""
    outs: list[RearSteerOutput] = []
    step = RearSteerController.step

    def recording(self, *args, **kw):
        out = step(self, *args, **kw)
        outs.append(out)
        return out

    monkeypatch.setattr(RearSteerController, 'step', recording)
    return outs


@pytest.mark.parametrize('configuration', ['active_ftc', 'combined_ftc'])
@pytest.mark.parametrize('seed', [4, 7, 8])
def test_noisy_steady_state_circle_does_not_crash(monkeypatch, configuration: str,
                                                  seed: int) -> None:
    """The shipped fault-free circle with the campaign's sensor noise: these seeds raised
    ZeroDivisionError at 3.7 s. Now: no exception, every series and rear-steer output finite,
    idle all run (no fault, no alarm), and the idle law on the start branch (|e1| small)."""
    from ftc_tools.headless import run_headless
    outs = _recorded(monkeypatch)
    run = run_headless(_noisy('steady_state_circle', seed), configuration, record=False)
    assert len(outs) == len(run.t)                          # the law ran every period
    assert all(finite_output(o) and not o.held for o in outs)
    for series in (run.rear_steer_ref, run.rear_steer_torque, run.front_steer_cmd,
                   run.lateral_offset, run.heading_error):
        assert np.all(np.isfinite(series))
    assert not np.any(run.rear_steer_active > 0.5)         # fault-free: never activated
    # fault-free tracking as on the other seeds (0.033-0.048 m measured)
    assert np.max(np.abs(run.lateral_offset)) < 0.1
    assert max(abs(o.e1) for o in outs) < 0.3              # 18 m when the end branch was taken


def test_stuck_front_steer_at_large_heading_error_does_not_crash(monkeypatch) -> None:
    """A campaign draw that crashed at 9.49 s (active_ftc, front steer stuck at 4.264 s on the
    lane change, noise seed 2714667656): the car spins, heading error > 60 deg while the rear
    steering is active, on a path whose heading is 0 (sin = 0). Now: no exception, finite
    outputs, the frame the path's ('XY') whatever the course."""
    from ftc_tools.headless import run_headless
    from vehicle_sim.faults import FaultSpec
    stuck = FaultSpec(kind='steer_stuck', target='front_steer', magnitude=0.0, onset_s=4.264)
    scenario = _noisy('chen2019_case1_lane_change_nofault', 2714667656, duration_s=10.0,
                      faults=(stuck,))
    outs = _recorded(monkeypatch)
    run = run_headless(scenario, 'active_ftc', record=False)
    assert all(finite_output(o) for o in outs)
    active = run.rear_steer_active > 0.5
    assert active.any()
    assert np.degrees(np.max(np.abs(run.heading_error[active]))) > 60.0   # the regime
    for series in (run.rear_steer_ref, run.rear_steer_torque, run.lateral_offset):
        assert np.all(np.isfinite(series))
    # after the lane change (x > 170 m, t > 8.5 s) the path runs along X: frame 'XY' only
    assert {o.frame for o, t in zip(outs, run.t) if t > 9.0} == {'XY'}
