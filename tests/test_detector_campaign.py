"""The learned detector's training campaign (issue 14): ``sensor_draws`` draws the sensor
realism per run (noise scale, gyro bias) after every other draw, so campaign files without it
draw what they drew before; the runs apply it, and runs.csv records it and reads it back."""
from __future__ import annotations

import dataclasses

import pytest

from ftc_tools import campaign
from ftc_tools.campaign_report import read_specs


def test_sensor_draws_are_drawn_in_range_and_change_nothing_else():
    config = campaign.load_campaign('detector')
    draws = config.sensor_draws
    assert draws.noise_scale == (1.0, 3.5) and dict(draws.biases) == {'yaw_rate_bias': (-0.0087, 0.0087)}
    specs = campaign.draw_runs(config, 300, 5)
    scales = [s.noise_scale for s in specs]
    biases = [dict(s.sensor_biases)['yaw_rate_bias'] for s in specs]
    assert 1.0 <= min(scales) < 1.2 and 3.3 < max(scales) <= 3.5
    assert -0.0087 <= min(biases) < -0.007 and 0.007 < max(biases) <= 0.0087
    # the same file without the section draws the same runs otherwise
    plain = dataclasses.replace(config, sensor_draws=campaign.SensorDraws())
    for a, b in zip(specs, campaign.draw_runs(plain, 300, 5)):
        assert dataclasses.replace(a, noise_scale=1.0, sensor_biases=()) == b
    s = specs[0]
    sensors = campaign.run_sensors(s, config)
    assert sensors['yaw_rate_noise_std'] == pytest.approx(config.sensors['yaw_rate_noise_std'] * s.noise_scale)
    assert sensors['yaw_rate_bias'] == dict(s.sensor_biases)['yaw_rate_bias']
    assert dict(campaign.run_scenario(s, config).sensor_overrides) == sensors


def test_shipped_campaign_has_no_sensor_draws():
    config = campaign.load_campaign()
    assert not config.sensor_draws.drawn
    s = campaign.draw_runs(config, 3, 1)[0]
    assert (s.noise_scale, s.sensor_biases) == (1.0, ())
    assert campaign.run_sensors(s, config) == dict(config.sensors)


def test_runs_csv_records_the_draws_and_reads_them_back(tmp_path):
    from ftc_tools.cli import main as cli
    out = tmp_path / 'camp'
    assert cli(['campaign', '--campaign', 'detector', '--runs', '4', '--seed', '3',
                '--duration', '6', '--workers', '1', '--out', str(out)]) == 0
    config = campaign.load_campaign(out / 'campaign.yaml')
    drawn = campaign.draw_runs(config, 4, 3, 6.0)
    assert read_specs(out / 'runs.csv', config) == drawn
    header = (out / 'runs.csv').read_text().splitlines()[0]
    assert 'noise_scale' in header and 'yaw_rate_bias' in header


def test_bad_sensor_draws_are_refused(tmp_path):
    text = campaign.resolve_campaign_file('detector').read_text()
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text.replace('  yaw_rate_bias: [-0.0087, 0.0087]', '  yaw_bias: [0, 1]'))
    with pytest.raises(campaign.CampaignError, match='yaw_bias'):
        campaign.load_campaign(bad)
