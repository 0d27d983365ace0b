"""The compiled period loop (ftc_tools.fused_loop) against the generic headless loop it
stands in for: the same series, and the generic loop wherever a run is not a normal one."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftc_tools import fused_loop
from ftc_tools.campaign import draw_runs, load_campaign, run_scenario
from ftc_tools.headless import SERIES_COLUMNS, node_params, run_headless
from vehicle_sim.scenario import load_scenario


def assert_same_series(a, b) -> None:
    """Every series of two runs equal to 1e-9 (issue 13 item 1). Both loops call the same
    kernels on the same arrays; the wiring between them differs only in where CPython or
    numba evaluates a hypot or an atan2, which a libm may round differently in the last bit:
    1e-9 leaves room for that and for nothing else (a wrong input is off by far more)."""
    for name, _ in SERIES_COLUMNS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-9, equal_nan=True, err_msg=name)


@pytest.mark.parametrize('scenario,configuration', [
    ('chen2019_case1_lane_change', 'passive_ftc'),
    ('chen2019_case2_circle', 'passive_ftc'),
    ('haddad2014_double_lane_change', 'no_ftc'),
    ('iso3888_1_double_lane_change', 'passive_ftc'),
])
def test_shipped_drives_equal_the_generic_loop(scenario, configuration):
    generic = run_headless(scenario, configuration, record=False, fused=False, duration_s=8.0)
    fused = run_headless(scenario, configuration, record=False, duration_s=8.0)
    assert (generic.loop, fused.loop) == ('generic', 'fused')
    assert_same_series(generic, fused)


def test_campaign_draws_equal_the_generic_loop():
    """The campaign's own draws: sensor noise of every channel, faults on every target, plant-
    only mass and inertia changes, speeds and frictions of the envelope."""
    config = load_campaign('envelope')
    config = dataclasses.replace(config, configurations=('passive_ftc', 'no_ftc'))
    specs = draw_runs(config, 12, seed=3, duration_s=6.0)
    targets, loops = set(), []
    for spec in specs:
        scenario = run_scenario(spec, config)
        params = node_params(scenario, spec.configuration)
        generic = run_headless(scenario, spec.configuration, record=False, params=params,
                               fused=False)
        fused = run_headless(scenario, spec.configuration, record=False, params=params)
        assert_same_series(generic, fused)
        targets.add(spec.fault.target if spec.fault is not None else None)
        loops.append(fused.loop)
    assert len(targets) >= 3, targets       # the draws reach several fault targets
    # most draws are normal runs; one of these spins at mu 0.33 (speed -12 m/s, outside the
    # path measurement's range: the stages hold) and is left to the generic loop
    assert loops.count('fused') >= 9, loops


def test_a_run_a_stage_would_hold_is_left_to_the_generic_loop():
    """An accelerometer biased beyond its physical range (50 m/s^2): the allocator, which
    reads it, holds its initial zero torques every period (plausibility), which only the
    generic loop does; the compiled loop refuses the run and run_headless gives the generic
    loop's result."""
    base = load_scenario('steady_state_circle')
    from vehicle_sim.scenario import FrozenDict
    scenario = dataclasses.replace(base, sensor_overrides=FrozenDict(
        {**base.sensor_overrides, 'accel_bias': 60.0}))
    from ftc_tools.headless import _stages
    from ftc_tools import configurations
    from vehicle_sim.simulation import Simulation
    from ftc_tools.headless import reference_path_message

    params = node_params(scenario, 'passive_ftc')
    stages = _stages(configurations.configuration('passive_ftc'), params)
    sim = Simulation(scenario, project_sensed=False)
    assert fused_loop.supported('passive_ftc', stages)
    assert fused_loop.run(sim, stages, 100, reference_path_message(sim.path)) is None
    generic = run_headless(scenario, 'passive_ftc', record=False, params=params, fused=False,
                           duration_s=1.0)
    fused = run_headless(scenario, 'passive_ftc', record=False, params=params, duration_s=1.0)
    assert fused.loop == 'generic'
    assert_same_series(generic, fused)
    # the same through overrides instead of params (the fallback rebuilds them)
    again = run_headless(scenario, 'passive_ftc', record=False, duration_s=1.0,
                         overrides={'smc': {'epsilon': 0.3}})
    assert again.loop == 'generic'
    assert_same_series(generic, again)


@pytest.mark.parametrize('configuration', ['nominal', 'active_ftc', 'combined_ftc', 'learned_ftc'])
def test_other_configurations_are_not_taken(configuration):
    from ftc_tools.headless import _stages
    from ftc_tools import configurations

    scenario = load_scenario('steady_state_circle')
    params = node_params(scenario, configuration)
    stages = _stages(configurations.configuration(configuration), params)
    assert not fused_loop.supported(configuration, stages)


def test_cpythons_hypot_in_numba():
    """py_hypot is math.hypot on normal floats (the speeds the loop takes): random pairs over
    twelve decades, signs and the special values; equal, not close (one algorithm)."""
    import math
    from vehicle_sim._kernel import py_hypot

    rng = np.random.default_rng(7)
    pairs = rng.normal(size=(20000, 2)) * 10.0 ** rng.integers(-6, 6, size=(20000, 1))
    for x, y in [*pairs.tolist(), (0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (1e308, 1e308),
                 (math.inf, math.nan), (math.nan, -math.inf), (math.nan, 1.0)]:
        want, got = math.hypot(x, y), py_hypot(x, y)
        assert got == want or (math.isnan(got) and math.isnan(want)), (x, y, got, want)
