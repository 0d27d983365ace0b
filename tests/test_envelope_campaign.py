"""
Envelope campaigns (issue 13 item 3): the campaign file draws the configuration, the speed,
the road friction and plant-only mass and yaw-inertia changes; faults act on every target;
each run records what its reference asks of the road, and the report splits the
path-following figures into feasible and infeasible draws. Headless runs, no ROS.
"""
from __future__ import annotations

import csv
import dataclasses
import json

from ftc_tools import campaign
from ftc_tools.campaign_report import read_specs, write_report
import pytest
import yaml

ENVELOPE = campaign.resolve_campaign_file('envelope')


def _draws(n: int, seed: int = 11) -> list[campaign.RunSpec]:
    return campaign.draw_runs(campaign.load_campaign('envelope'), n, seed)


def test_the_envelope_file_draws_every_configuration_target_and_range():
    config = campaign.load_campaign('envelope')
    assert ENVELOPE.name == 'envelope.yaml' and config.envelope.drawn
    specs = _draws(600)
    assert {s.configuration for s in specs} == {
        'nominal', 'no_ftc', 'passive_ftc', 'active_ftc', 'combined_ftc'}
    assert {s.fault.target for s in specs if s.fault} == {
        'front_steer', 'rear_steer', 'front_left', 'front_right', 'rear_left', 'rear_right', 'body'}
    env = config.envelope
    for s in specs:
        assert env.speed_mps[0] <= s.speed_mps <= env.speed_mps[1]
        assert env.mu[0] <= s.mu <= env.mu[1]
        assert env.plant_mass_scale[0] <= s.mass_scale <= env.plant_mass_scale[1]
        assert env.plant_yaw_inertia_scale[0] <= s.yaw_inertia_scale <= env.plant_yaw_inertia_scale[1]
    # run i's draws depend on (seed, i) only
    again = campaign.draw_run(config, 11, 417, {n: s.duration_s for n, s in (
        (sp.scenario, sp) for sp in specs)})
    assert again == specs[417]


def test_a_campaign_without_envelope_draws_keeps_the_scenarios_operating_point():
    """campaign.yaml draws no operating point: the runs drive the base scenarios as they are
    (the golden campaign's draws do not move)."""
    config = campaign.load_campaign()
    assert not config.envelope.drawn and config.configurations == ('passive_ftc',)
    for s in campaign.draw_runs(config, 50, 3):
        assert (s.configuration, s.speed_mps, s.mu, s.mass_scale, s.yaw_inertia_scale) == (
            'passive_ftc', None, None, 1.0, 1.0)


def test_physical_demand_of_the_circle_is_v_squared_over_r():
    """steady_state_circle (R = 50 m): the reference needs v^2/R of lateral acceleration at any
    speed (the lengthened path is more of the same circle); the draw is feasible iff that is
    at most mu g. The path's knots carry rho = 1/R exactly, so only rounding separates them."""
    from ftc_common.vehicle import G_ACC

    config = campaign.load_campaign('envelope')
    base = campaign.RunSpec(0, 'steady_state_circle', 20.0, 1, None, 'test', 'passive_ftc')
    for v, mu in ((10.0, 0.3), (25.0, 1.2), (29.0, 1.2)):
        d = campaign.physical_demand(dataclasses.replace(base, speed_mps=v, mu=mu), config)
        assert d['peak_lat_acc_mps2'] == pytest.approx(v * v / 50.0, rel=1e-12)
        assert d['demand_mu_g'] == pytest.approx(v * v / 50.0 / (mu * G_ACC), rel=1e-12)
        assert d['feasible'] == (v * v / 50.0 <= mu * G_ACC)
    # no envelope: the scenario's own speed (12 m/s) and mu (1.0)
    d = campaign.physical_demand(base, campaign.load_campaign())
    assert (d['speed_mps'], d['mu']) == (12.0, 1.0)
    assert d['peak_lat_acc_mps2'] == pytest.approx(144.0 / 50.0, rel=1e-12)


def test_a_runs_scenario_changes_the_plant_only():
    """The drawn mass and yaw inertia reach the plant (Simulation's vehicle); the controllers'
    parameters keep the nominal vehicle; speed and mu reach both, and the path covers the
    drive."""
    from ftc_common.vehicle import vehicle_params
    from ftc_tools.headless import node_params
    from vehicle_sim.simulation import Simulation

    config = campaign.load_campaign('envelope')
    spec = campaign.RunSpec(3, 'chen2019_case1_lane_change_nofault', 20.0, 7, None, 'test',
                            'combined_ftc', 29.5, 0.4, 1.2, 0.8)
    sc = campaign.run_scenario(spec, config)
    nominal = vehicle_params(sc.vehicle, sc.vehicle_overrides)
    plant = Simulation(sc).vehicle
    assert plant.m == pytest.approx(1.2 * nominal.m, rel=1e-15)
    assert plant.Iz == pytest.approx(0.8 * nominal.Iz, rel=1e-15)
    assert (sc.speed, sc.mu) == (29.5, 0.4) and sc.make_path().length >= 29.5 * 20.0
    params = node_params(sc, 'combined_ftc')
    vehicles = {p['vehicle'] for p in params.values() if 'vehicle' in p}
    assert vehicles and all(vehicle_params(v) == nominal for v in vehicles)
    assert params['path_tracker']['reference_speed'] == 29.5
    assert {p['mu_road'] for p in params.values() if 'mu_road' in p} == {0.4}


def test_a_campaign_run_judges_the_cone_lanes_as_the_run_metrics_do():
    """One lane-departure rule (ftc_tools.metrics.lane_departure): on the ISO 3888-1 track the
    campaign's left_lane is the run metrics' left_lane, cone lanes included."""
    from ftc_tools.headless import run_headless

    config = campaign.load_campaign('envelope')
    spec = campaign.RunSpec(0, 'iso3888_1_double_lane_change_nofault', 12.0, 5, None, 'test',
                            'passive_ftc', 24.0, 1.0)
    result = campaign.run_spec(spec, config)
    metrics = run_headless(campaign.run_scenario(spec, config), 'passive_ftc').metrics
    assert result['left_lane'] == metrics['left_lane']
    # the run's t_k = k*period against the bag's stamps: equal to rounding
    assert result['left_lane_time_s'] == pytest.approx(metrics['left_lane_time_s'], abs=1e-9)
    assert result['max_abs_e_m'] == pytest.approx(metrics['max_abs_lateral_offset_m'], abs=0.0)


@pytest.fixture(scope='module')
def envelope_campaign(tmp_path_factory):
    """A 10-run envelope campaign, cut to 6 s (onsets in [3, 4] s) to keep the suite fast."""
    base = tmp_path_factory.mktemp('envelope')
    data = yaml.safe_load(ENVELOPE.read_text())
    data['onset_s'] = [3.0, 4.0]
    file = base / 'envelope6.yaml'
    file.write_text(yaml.safe_dump(data, sort_keys=False))
    out = base / 'c'
    summary = campaign.run_campaign(out, 10, workers=2, seed=21, campaign_file=file,
                                    duration_s=6.0, progress=False)
    return out, summary


def test_the_envelope_campaign_splits_feasible_and_infeasible_draws(envelope_campaign):
    out, summary = envelope_campaign
    with open(out / 'runs.csv', newline='') as fh:
        rows = list(csv.DictReader(fh))
    assert summary['runs_crashed'] == 0
    env = json.loads((out / 'summary.json').read_text())['envelope']
    assert set(env) == {r['configuration'] for r in rows}
    for conf, groups in env.items():
        for label, flag in (('feasible', 'true'), ('infeasible', 'false')):
            mine = [r for r in rows if r['configuration'] == conf and r['feasible'] == flag]
            assert groups[label]['runs'] == len(mine)
            assert groups[label]['in_lane'] == sum(r['left_lane'] == 'false' for r in mine)
    for r in rows:   # the demand column is v^2 max|rho| over mu g, the flag its comparison
        assert float(r['demand_mu_g']) == pytest.approx(
            float(r['peak_lat_acc_mps2']) / (float(r['mu']) * 9.81), rel=1e-12)
        assert (r['feasible'] == 'true') == (float(r['demand_mu_g']) <= 1.0)
    assert 'Path following over the envelope' in (out / 'summary.md').read_text()
    # the rows read back as the runs that were drawn
    assert read_specs(out / 'runs.csv', campaign.load_campaign(out / 'campaign.yaml')) == \
        campaign.draw_runs(campaign.load_campaign(out / 'campaign.yaml'), 10, 21, 6.0)


def test_the_report_plots_max_e_over_speed_and_friction(envelope_campaign, tmp_path):
    out, _ = envelope_campaign
    written = write_report(out, tmp_path / 'r')
    png = tmp_path / 'r' / 'envelope.png'
    assert png in written and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    report = (tmp_path / 'r' / 'report.md').read_text()
    assert '## Path following over the envelope' in report and 'envelope.png' in report


@pytest.mark.parametrize('text, message', [
    ('envelope: {speed_mps: [10, 80]}', 'envelope.speed_mps'),
    ('envelope: {mu: [0.9, 0.3]}', 'exceeds max'),
    ('envelope: {wind: [0, 1]}', 'unknown key(s) wind'),
    ('configuration: [passive_ftc, passive_ftc]', 'distinct'),
    ('configuration: [passive_ftc, fast_ftc]', "'fast_ftc' is unknown"),
])
def test_bad_envelope_keys_are_one_sentence(tmp_path, text, message):
    data = yaml.safe_load(ENVELOPE.read_text())
    data.update(yaml.safe_load(text))
    file = tmp_path / 'bad.yaml'
    file.write_text(yaml.safe_dump(data))
    with pytest.raises(campaign.CampaignError) as err:
        campaign.load_campaign(file)
    assert message in str(err.value) and '\n' not in str(err.value)


def test_a_missing_campaign_names_the_shipped_ones():
    with pytest.raises(campaign.CampaignError) as err:
        campaign.load_campaign('no_such_campaign')
    assert 'shipped campaigns: campaign, detector, detector_learned_ftc, envelope' in str(err.value)
