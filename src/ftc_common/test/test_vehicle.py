"""VehicleParams, its YAML file and the derived quantities (docs/equations.md 1.1, 1.2, eq 29)."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ftc_common.vehicle import (
    G_ACC, VehicleParams, load_vehicle_params, resolve_vehicle_file, static_wheel_loads,
    wheel_positions)
from ftc_common.wheels import INDEX, WHEELS

CONFIG = Path(__file__).resolve().parents[1] / "config" / "vehicle_chen2019.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "vehicle_test.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _lines_without(field: str) -> str:
    return "".join(line for line in CONFIG.read_text().splitlines(keepends=True)
                   if not line.startswith(f"{field}:"))


def test_yaml_equals_dataclass_defaults():
    # The dataclass defaults and the shipped file must be one parameter set, field by field.
    assert load_vehicle_params("chen2019") == VehicleParams()
    assert load_vehicle_params(str(CONFIG)) == VehicleParams()


def test_table1_values():
    p = load_vehicle_params()
    assert (p.m, p.Iz, p.lf, p.lr, p.bf, p.br, p.r) == (800.0, 1000.0, 0.795, 0.975, 0.775,
                                                        0.775, 0.245)
    assert (p.Cf, p.Cr, p.tyre_factor) == (60000.0, 40000.0, 1.0)
    assert p.motor_torque_max == 400.0 and p.h == 0.5


def test_every_yaml_key_line_is_commented_with_a_unit():
    for line in CONFIG.read_text().splitlines():
        if line and not line.startswith("#"):
            assert "#" in line and "[" in line.split("#", 1)[1], f"uncommented: {line!r}"


def test_derived_geometry_and_loads():
    p = VehicleParams()
    assert p.l == pytest.approx(1.77, abs=1e-12)
    front, rear = p.static_axle_loads
    # docs/equations.md 1.8: Fz = 2161.5 N per front wheel, 1762.5 N per rear wheel (rounded to 0.1).
    loads = static_wheel_loads(p)
    assert loads[INDEX["front_left"]] == pytest.approx(2161.5, abs=0.1)
    assert loads[INDEX["front_right"]] == pytest.approx(2161.5, abs=0.1)
    assert loads[INDEX["rear_left"]] == pytest.approx(1762.5, abs=0.1)
    assert loads[INDEX["rear_right"]] == pytest.approx(1762.5, abs=0.1)
    assert p.static_wheel_loads == tuple(loads)
    # The loads must add up to the weight (rounding only).
    assert loads.sum() == pytest.approx(p.m * G_ACC, rel=1e-12)
    assert front + rear == pytest.approx(p.m * G_ACC, rel=1e-12)


def test_wheel_positions_follow_wheels_order():
    p = VehicleParams()
    x, y = wheel_positions(p)
    expected = {"front_left": (p.lf, p.bf), "front_right": (p.lf, -p.bf),
                "rear_left": (-p.lr, p.br), "rear_right": (-p.lr, -p.br)}
    for i, name in enumerate(WHEELS):
        assert (x[i], y[i]) == expected[name]


def test_oversteer_and_critical_speed():
    # docs/equations.md 1.2: factor 1 -> oversteer, critical speed 32.9 m/s; factor 2 -> 46.5 m/s
    # (quoted to 0.1 m/s, hence abs=0.05).
    p = VehicleParams()
    assert p.understeer_gradient < 0.0
    assert p.Cf_axle * p.lf - p.Cr_axle * p.lr == pytest.approx(8700.0)
    assert p.critical_speed == pytest.approx(32.9, abs=0.05)
    p2 = load_vehicle_params(overrides={"tyre_factor": 2.0})
    assert p2.Cf_axle == 120000.0 and p2.critical_speed == pytest.approx(46.5, abs=0.05)
    under = dataclasses.replace(p, Cf=p.Cr, Cr=p.Cf)  # Cr*lr = 58500 > Cf*lf = 31800
    assert under.understeer_gradient > 0.0 and math.isinf(under.critical_speed)


def test_overrides_are_applied_and_checked():
    p = load_vehicle_params(overrides={"m": 900.0, "h": 0.6})
    assert (p.m, p.h) == (900.0, 0.6)
    with pytest.raises(ValueError, match=r"overrides.*'m'.*\[100, 5000\]"):
        load_vehicle_params(overrides={"m": -1.0})
    with pytest.raises(ValueError, match=r"unknown field 'mass'"):
        load_vehicle_params(overrides={"mass": 900.0})


def test_unknown_key_is_refused(tmp_path):
    path = _write(tmp_path, CONFIG.read_text() + "colour: 3.0\n")
    with pytest.raises(ValueError, match=r"vehicle_test\.yaml: unknown field 'colour'"):
        load_vehicle_params(str(path))


def test_missing_key_is_refused(tmp_path):
    path = _write(tmp_path, _lines_without("Iz"))
    with pytest.raises(ValueError, match=r"vehicle_test\.yaml: missing field 'Iz'.*\[50, 20000\]"):
        load_vehicle_params(str(path))


@pytest.mark.parametrize("value", ["heavy", "true", "[1, 2]", ".nan"])
def test_non_numeric_value_is_refused(tmp_path, value):
    path = _write(tmp_path, _lines_without("m") + f"m: {value}\n")
    with pytest.raises(ValueError, match=r"vehicle_test\.yaml: field 'm' .*\[100, 5000\] kg"):
        load_vehicle_params(str(path))


def test_out_of_range_value_is_refused(tmp_path):
    path = _write(tmp_path, CONFIG.read_text().replace("\nh: 0.50", "\nh: 5.0"))
    with pytest.raises(ValueError, match=r"vehicle_test\.yaml: field 'h' = 5\.0 is out of range; "
                                         r"allowed range \[0\.1, 1\.5\] m"):
        load_vehicle_params(str(path))


def test_numeric_text_is_accepted(tmp_path):
    # YAML 1.1 reads 6e4 (no dot) as a string; it is still a number for the user.
    path = _write(tmp_path, _lines_without("Cf") + "Cf: 6e4\n")
    assert load_vehicle_params(str(path)).Cf == 60000.0


def test_direct_construction_is_validated():
    with pytest.raises(ValueError, match=r"'lf'.*out of range"):
        VehicleParams(lf=0.0)


def test_unknown_set_name():
    with pytest.raises(FileNotFoundError, match="vehicle_nosuchcar.yaml"):
        resolve_vehicle_file("nosuchcar")


def test_static_loads_scale_with_geometry():
    # eq 29 at rest: front share lr/l; check against the formula for a non-default car.
    p = VehicleParams(lf=1.0, lr=1.5, m=1200.0)
    loads = static_wheel_loads(p)
    np.testing.assert_allclose(loads[:2], 1200.0 * G_ACC * 1.5 / 2.5 / 2.0, rtol=1e-12)
    np.testing.assert_allclose(loads[2:], 1200.0 * G_ACC * 1.0 / 2.5 / 2.0, rtol=1e-12)


def test_cached_vehicle_params_equal_a_fresh_load(tmp_path) -> None:
    from ftc_common.vehicle import load_vehicle_params, resolve_vehicle_file, vehicle_params

    first = vehicle_params("chen2019")
    assert first == load_vehicle_params("chen2019") and vehicle_params("chen2019") is first
    over = vehicle_params("chen2019", {"m": first.m + 100.0})
    assert over == load_vehicle_params("chen2019", {"m": first.m + 100.0}) and over != first
    # a file path: re-read when its content changes
    path = tmp_path / "vehicle.yaml"
    text = resolve_vehicle_file("chen2019").read_text()
    path.write_text(text)
    assert vehicle_params(str(path)) == first
    lines = [f"m: {first.m + 1.0}" if line.startswith("m:") else line
             for line in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    assert vehicle_params(str(path)).m == first.m + 1.0
    with pytest.raises(FileNotFoundError):
        vehicle_params(str(tmp_path / "missing.yaml"))
