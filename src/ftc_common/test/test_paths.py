"""Tests of ftc_common.paths: geometry of every path type and projection (docs/equations.md 0, 1.3)."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from ftc_common.paths import (PATH_TYPES, PathParamError, _project_kernel, cone_lanes,
                              dlc_reference, make_path, wrap_angle)

ALL_TYPES = sorted(PATH_TYPES)


def offset_point(path, s: float, e: float) -> tuple[float, float]:
    """Point at lateral offset e (> 0 left) from the path point at s."""
    x, y, h = path.pose_at(s)
    return x - e * math.sin(h), y + e * math.cos(h)


# --- geometry ---------------------------------------------------------------------------------


def test_circle_then_line_curvature_and_geometry() -> None:
    path = make_path("circle_then_line", {"radius_m": 100.0, "line_m": 50.0})
    arc = 100.0 * math.pi / 2.0
    assert path.length == pytest.approx(arc + 50.0)
    for s in np.linspace(0.0, arc - 1e-6, 50):
        assert path.curvature_at(s) == pytest.approx(-1.0 / 100.0, abs=1e-15)
    assert path.curvature_at(arc + 1.0) == 0.0
    # turning right from the origin: centre at (0, -R); the arc ends at (R, -R) heading -pi/2
    x, y, h = path.pose_at(arc)
    assert (x, y, h) == pytest.approx((100.0, -100.0, -math.pi / 2.0), abs=1e-9)
    for s in np.linspace(0.0, arc, 37):
        x, y, _ = path.pose_at(s)
        assert math.hypot(x, y + 100.0) == pytest.approx(100.0, abs=1e-9)


def test_circle_distance_to_centre_gives_exact_offset() -> None:
    path = make_path("circle", {"radius_m": 40.0, "direction": "left", "turns": 1.0})
    assert path.curvature_at(10.0) == pytest.approx(1.0 / 40.0)
    for ang in np.linspace(0.01, 2 * math.pi - 0.01, 101):  # includes points between knots
        for e in (-2.0, 0.7, 5.0):
            r = 40.0 - e  # centre (0, 40); e > 0 (left) is towards the centre for a left turn
            x, y = r * math.sin(ang), 40.0 - r * math.cos(ang)
            proj = path.project(x, y, s_hint=40.0 * ang)
            assert proj.lateral_offset == pytest.approx(e, abs=1e-9)
            assert proj.s == pytest.approx(40.0 * ang, abs=1e-9)


@pytest.mark.parametrize("shift, length", [(5.0, 80.0), (5.0, 20.0), (-3.0, 50.0)])
def test_lane_change_shift_is_exact(shift: float, length: float) -> None:
    path = make_path("clothoid_lane_change",
                     {"shift_m": shift, "change_length_m": length, "start_x_m": 90.0,
                      "after_m": 100.0})
    x0, y0, h0 = path.pose_at(0.0)
    xe, ye, he = path.pose_at(path.length)
    assert (x0, y0, h0) == (0.0, 0.0, 0.0)
    assert ye - y0 == pytest.approx(shift, abs=1e-9)
    assert xe == pytest.approx(90.0 + length + 100.0, abs=1e-9)
    assert he == pytest.approx(0.0, abs=1e-12)
    # straight until x = 90, exactly shifted from x = 90 + L on
    for s in (10.0, 89.9):
        assert path.pose_at(s).y == 0.0
    s_after = path.project(90.0 + length + 1.0, shift).s
    assert path.pose_at(s_after).y == pytest.approx(shift, abs=1e-9)
    assert path.curvature_at(s_after) == pytest.approx(0.0, abs=1e-12)


def test_lane_change_peak_curvature_and_lateral_acceleration() -> None:
    """docs/equations.md 1.10: kappa_m = 8A/L^2 (small angle) = 0.00625 1/m, ay = 2.5 m/s^2."""
    path = make_path("clothoid_lane_change", {})
    k = path.sample(0.01).curvature
    kappa_m = float(np.max(k))
    assert float(np.min(k)) == pytest.approx(-kappa_m, rel=1e-4)  # samples miss the exact peaks
    assert kappa_m == pytest.approx(8 * 5.0 / 80.0 ** 2, rel=0.01)  # exact value is 0.43 % lower
    assert 20.0 ** 2 * kappa_m == pytest.approx(2.5, rel=0.01)
    # literal seed-000 setting (L = 20 m): ~0.1 1/m, ~40 m/s^2 - not drivable (4.1 item 13)
    literal = make_path("clothoid_lane_change", {"change_length_m": 20.0})
    assert 20.0 ** 2 * float(np.max(literal.sample(0.01).curvature)) > 30.0


def test_lane_change_curvature_is_continuous() -> None:
    path = make_path("clothoid_lane_change", {})
    k = path.sample(0.05).curvature
    # triangle profile: slope kappa_m / (L/4) ~ 3.1e-4 1/m^2, i.e. ~1.6e-5 per sample; a step
    # would be ~kappa_m = 6.2e-3
    assert np.max(np.abs(np.diff(k))) < 2e-5


def test_lane_change_lanes() -> None:
    path = make_path("clothoid_lane_change", {}, lane_width_m=5.0)
    initial, target = path.lanes
    assert (initial.y_centre, target.y_centre, initial.width) == (0.0, 5.0, 5.0)
    assert initial.y_left == target.y_right
    assert path.lanes_at(100.0) == path.lanes
    assert path.lane_width == 5.0


def test_smooth_dlc_matches_equations_2_8() -> None:
    path = make_path("smooth_double_lane_change", {"x_end_m": 150.0})
    for x in np.linspace(0.0, 150.0, 301):
        z1 = (2.4 / 25.0) * (x - 27.19) - 1.2
        z2 = (2.4 / 21.95) * (x - 56.46) - 1.2
        y_ref = 4.05 / 2 * (1 + math.tanh(z1)) - 5.7 / 2 * (1 + math.tanh(z2))
        psi_ref = math.atan(4.05 * (1.2 / 25) / math.cosh(z1) ** 2
                            - 5.7 * (1.2 / 21.95) / math.cosh(z2) ** 2)
        proj = path.project(x, y_ref, heading=psi_ref)
        assert proj.x_ref == pytest.approx(x, abs=1e-9)
        assert proj.y_ref == pytest.approx(y_ref, abs=1e-9)
        assert proj.lateral_offset == pytest.approx(0.0, abs=1e-9)
        assert proj.heading == pytest.approx(psi_ref, abs=1e-9)
        assert proj.heading_error == pytest.approx(0.0, abs=1e-9)
    assert path.pose_at(path.length).y == pytest.approx(-1.65, abs=1e-6)


def test_smooth_dlc_peak_second_derivative() -> None:
    """docs/equations.md 2.8: peak |Yp''| = 0.028 1/m at X = 61 m; peak path angle 17 deg."""
    x = np.linspace(0.0, 200.0, 200001)
    _, dy, ddy = dlc_reference(x)
    i = int(np.argmax(np.abs(ddy)))
    assert abs(ddy[i]) == pytest.approx(0.028, abs=0.001)
    assert x[i] == pytest.approx(61.0, abs=1.0)
    assert math.degrees(np.max(np.abs(np.arctan(dy)))) == pytest.approx(17.0, abs=1.0)
    # the path's curvature agrees with Y'' / (1 + Y'^2)^1.5
    path = make_path("smooth_double_lane_change", {})
    s = path.project(x[i], dlc_reference(x[i])[0]).s
    # curvature is linear between knots 0.1 m apart: relative error ~1e-5
    assert path.curvature_at(s) == pytest.approx(ddy[i] / (1 + dy[i] ** 2) ** 1.5, rel=1e-4)


def test_iso3888_centreline_through_lane_centres() -> None:
    w = 1.7
    path = make_path("iso3888_double_lane_change",
                     {"vehicle_width_m": w, "lead_in_m": 10.0, "line": "lane_centres"})
    lanes = {lane.name: lane for lane in path.lanes}
    assert [lane.name for lane in path.lanes] == ["section_1", "section_3", "section_5",
                                                  "section_6"]
    w1, w3, w5 = 1.1 * w + 0.25, 1.2 * w + 0.25, 1.3 * w + 0.25
    assert [lanes[n].width for n in lanes] == pytest.approx([w1, w3, w5, w5])
    # section x ranges 15 / (30) / 25 / (25) / 15 / 15 m from the lead-in
    assert [(lanes[n].x_start, lanes[n].x_end) for n in lanes] == pytest.approx(
        [(10.0, 25.0), (55.0, 80.0), (105.0, 120.0), (120.0, 135.0)])
    # offset 3.5 m between the right-hand lines of sections 1 and 3; exit shares entry's right line
    assert lanes["section_3"].y_right - lanes["section_1"].y_right == pytest.approx(3.5)
    assert lanes["section_5"].y_right == pytest.approx(lanes["section_1"].y_right)
    for lane in path.lanes:
        for x in np.linspace(lane.x_start, lane.x_end, 41):
            proj = path.project(x, lane.y_centre)
            assert proj.lateral_offset == pytest.approx(0.0, abs=1e-9)
            assert proj.heading == pytest.approx(0.0, abs=1e-12)
    # the whole centreline stays inside the lane where a lane exists
    samples = path.sample(0.05)
    for x, y in zip(samples.x, samples.y):
        for lane in path.lanes_at(x):
            assert lane.contains(x, y)



V_80 = 80.0 / 3.6  # [m/s] the speed ISO 3888-1 is driven at


def _iso_bands(path, w: float):
    """(lane, lowest y, highest y) of a centred body of width w in each cone lane (heading
    ignored: the body's y extent is +-w/2, Iso3888Params)."""
    return [(lane, lane.y_right + w / 2, lane.y_left - w / 2) for lane in path.lanes]


@pytest.mark.parametrize("params", [{}, {"direction": "right"}, {"vehicle_width_m": 2.2},
                                    {"lead_in_m": 30.0, "lead_out_m": 50.0},
                                    {"lane_offset_m": 0.6}, {"ramp_fraction": 1.0}])
def test_iso3888_drivable_line_keeps_the_body_in_every_cone_lane(params: dict) -> None:
    w = params.get("vehicle_width_m", 1.7)
    path = make_path("iso3888_double_lane_change", params)
    assert path.pose_at(0.0) == (0.0, 0.0, 0.0)  # starts at the origin heading +x
    samples = path.sample(0.01)
    covered = 0
    for lane, lo, hi in _iso_bands(path, w):
        inside = (samples.x >= lane.x_start) & (samples.x <= lane.x_end)
        covered += int(np.count_nonzero(inside))
        y = samples.y[inside]
        # the line sits 1e-6 m inside the binding cone line (_ISO_INSET_M); the Hermite
        # interpolant is within 1e-9 m of the geometry, so no tolerance is needed
        assert np.all(y >= lo) and np.all(y <= hi), (lane.name, y.min() - lo, hi - y.max())
        # aligned with the lane: straight, heading 0 (rounding of the integrated heading)
        np.testing.assert_allclose(samples.heading[inside], 0.0, atol=1e-12)
        np.testing.assert_allclose(samples.curvature[inside], 0.0, atol=1e-12)
    assert covered >= 6990  # 70 m of cone lanes every 1 cm: the lanes were sampled


def test_iso3888_drivable_line_touches_the_binding_cone_lines() -> None:
    """Gentlest: the line uses the lanes' whole room where it shortens a transition."""
    w = 1.7
    path = make_path("iso3888_double_lane_change", {})
    bands = {lane.name: (lo, hi) for lane, lo, hi in _iso_bands(path, w)}
    assert bands["section_3"][0] == pytest.approx(3.290, abs=1e-12)
    assert bands["section_5"][1] == pytest.approx(0.550, abs=1e-12)
    for x, name, edge in ((50.0, "section_3", 0), (100.0, "section_5", 1), (120.0, "section_6", 1)):
        y = path.pose_at(path.project(x, 0.0).s).y
        assert y == pytest.approx(bands[name][edge], abs=1.1e-6)
    assert path.pose_at(path.project(5.0, 0.0).s).y == 0.0  # section 1 on the entry centre


def test_iso3888_drivable_peak_curvature_and_lateral_acceleration() -> None:
    path = make_path("iso3888_double_lane_change", {})
    k = path.sample(0.005).curvature
    peak = float(np.max(np.abs(k)))
    # the documented peak (Iso3888Params, docs/equations.md 2.8), given to 5 digits: rel 1e-4
    # covers the rounding (the arcs have constant curvature, so sampling does not miss it)
    assert peak == pytest.approx(0.019794, rel=1e-4)
    assert float(np.min(k)) == pytest.approx(-peak, rel=1e-9)   # section 4 turns right
    old = float(np.max(np.abs(make_path("iso3888_double_lane_change",
                                        {"line": "lane_centres"}).sample(0.005).curvature)))
    assert old == pytest.approx(0.0428, abs=5e-5) and peak < 0.5 * old
    # per speed: ay = v^2 * peak (documented 5.49, 7.48, 9.77 m/s^2)
    assert [round((v / 3.6) ** 2 * peak, 2) for v in (60.0, 70.0, 80.0)] == [5.50, 7.48, 9.77]
    # 0.7 g on mu = 1 at 18.6 m/s; the shipped scenario drives 18.5 m/s (0.69 g)
    assert math.sqrt(0.7 * 9.81 / peak) == pytest.approx(18.63, abs=0.01)


def test_iso3888_no_aligned_line_needs_less_than_the_two_arc_bound() -> None:
    """Physics: in section 4 a line straight in both cone lanes (heading 0 at x = 70 and 95 m)
    must shift by at least h = 2.74 m (the gap between the lanes' bands for a 1.7 m body) in
    L = 25 m. With |curvature| <= K the heading cannot grow faster than K per metre and must
    be back to 0 at the end, so the largest shift is the two tangent arcs' (turn +K to the
    peak heading theta, then -K): h = 2 (1 - cos theta)/K, L = 2 sin(theta)/K, i.e.
    K >= 2 sin(2 atan(h/L))/L (small angle: y'' <= K with y' = 0 at both ends gives
    h <= K L^2/4). At 80 km/h that is 8.56 m/s^2 (8.66 small angle: the issue's "about
    8.7"), 0.87 g: above 0.7 g on any road, whatever the controller."""
    path = make_path("iso3888_double_lane_change", {})
    bands = {lane.name: (lo, hi) for lane, lo, hi in _iso_bands(path, 1.7)}
    h, length = bands["section_3"][0] - bands["section_5"][1], 25.0
    assert h == pytest.approx(2.74, abs=1e-12)
    bound = 2.0 * math.sin(2.0 * math.atan2(h, length)) / length
    assert V_80 ** 2 * bound == pytest.approx(8.557, abs=1e-3)
    assert V_80 ** 2 * 4.0 * h / length ** 2 == pytest.approx(8.66, abs=0.01)
    assert V_80 ** 2 * bound > 0.7 * 9.81
    peak = float(np.max(np.abs(path.sample(0.005).curvature)))
    assert peak >= bound and V_80 ** 2 * peak >= 8.7
    # the smoothing costs 14 % over the bound; short ramps approach it from above
    assert peak / bound == pytest.approx(1.142, abs=1e-3)
    near = make_path("iso3888_double_lane_change", {"ramp_fraction": 1e-3})
    near_peak = float(np.max(np.abs(near.sample(0.005).curvature)))
    assert bound < near_peak < bound * 1.001


@pytest.mark.parametrize("line", ["drivable", "lane_centres"])
def test_iso3888_curvature_is_continuous(line: str) -> None:
    path = make_path("iso3888_double_lane_change", {"line": line})
    knots = path.knots()
    # no curvature jump: every repeated s (a piece boundary with a jump) has equal curvatures
    same_s = np.flatnonzero(np.diff(knots.s) == 0.0)
    np.testing.assert_array_equal(knots.curvature[same_s], knots.curvature[same_s + 1])
    ds = 0.01
    samples = path.sample(ds)
    # steepest ramp of the drivable line: K/r = 0.019794 / 1.576 m = 0.0126 1/m^2, i.e.
    # 1.3e-4 per 1 cm sample (lane_centres: 0.0428/6.3 m, 6.8e-5); a step would be ~K
    assert np.max(np.abs(np.diff(samples.curvature))) < 1.5e-4
    # heading continuous: it turns by at most the peak |curvature| per metre (1 % for the
    # chord of the samples), and the line never turns back
    peak = np.max(np.abs(samples.curvature))
    assert np.max(np.abs(np.diff(samples.heading))) <= 1.01 * peak * ds
    assert np.all(np.diff(samples.x) > 0.0)


def test_iso3888_small_lane_offset_has_a_straight_section_4() -> None:
    # bands of sections 3 and 5 overlap (offset 0.6 m, w 1.7 m: 0.390 m <= 0.550 m): the
    # gentlest line needs no second S-curve
    path = make_path("iso3888_double_lane_change", {"lane_offset_m": 0.6})
    samples = path.sample(0.01)
    after = samples.x >= 45.0
    np.testing.assert_allclose(samples.curvature[after], 0.0, atol=1e-12)
    np.testing.assert_allclose(samples.y[after], 0.6 - 0.085 - 0.125 + 1e-6, atol=1e-12)


def test_cone_lanes_only_for_the_iso_track() -> None:
    iso = make_path("iso3888_double_lane_change", {})
    assert cone_lanes(iso) == iso.lanes and len(iso.lanes) == 4
    iso2 = make_path("iso3888_2_obstacle_avoidance", {})
    assert cone_lanes(iso2) == iso2.lanes and len(iso2.lanes) == 3
    for path_type in ("straight", "clothoid_lane_change", "smooth_double_lane_change"):
        assert cone_lanes(make_path(path_type, {})) == ()


@pytest.mark.parametrize("line", ["drivable", "lane_centres"])
def test_iso3888_right_is_mirror_of_left(line: str) -> None:
    left = make_path("iso3888_double_lane_change", {"line": line})
    right = make_path("iso3888_double_lane_change", {"direction": "right", "line": line})
    sl, sr = left.sample(0.5), right.sample(0.5)
    np.testing.assert_allclose(sl.y, -sr.y, atol=1e-12)
    np.testing.assert_allclose(sl.curvature, -sr.curvature, atol=1e-12)



@pytest.mark.parametrize("params", [{}, {"direction": "right"}, {"vehicle_width_m": 2.2},
                                    {"lead_in_m": 16.0, "lead_out_m": 25.0},
                                    {"ramp_fraction": 0.25}])
def test_iso3888_2_line_keeps_the_body_in_every_cone_lane(params: dict) -> None:
    """ISO 3888-2: the three cone lanes have the standard's lengths (12, 11, 12 m at 0, 25.5
    and 49 m of the 61 m track) and widths (1.1w + 0.25, w + 1, max(1.3w + 0.25, 3)), and the
    line keeps a w-wide body inside each, straight in it."""
    w = params.get("vehicle_width_m", 1.7)
    x0 = params.get("lead_in_m", 0.0)
    path = make_path("iso3888_2_obstacle_avoidance", params)
    assert cone_lanes(path) == path.lanes and [ln.name for ln in path.lanes] == [
        "section_1", "section_3", "section_5"]
    spans = [(ln.x_start - x0, ln.x_end - x0, ln.y_left - ln.y_right) for ln in path.lanes]
    expected = [(0.0, 12.0, 1.1 * w + 0.25), (25.5, 36.5, w + 1.0),
                (49.0, 61.0, max(1.3 * w + 0.25, 3.0))]
    for got, want in zip(spans, expected):
        assert got == pytest.approx(want, abs=1e-12)
    entry, side, _ = path.lanes
    sign = -1.0 if params.get("direction") == "right" else 1.0
    # the 1 m offset between the entry's and the side lane's facing cone lines
    gap = side.y_right - entry.y_left if sign > 0 else entry.y_right - side.y_left
    assert gap == pytest.approx(1.0, abs=1e-12)
    samples = path.sample(0.01)
    for lane, lo, hi in _iso_bands(path, w):
        inside = (samples.x >= lane.x_start) & (samples.x <= lane.x_end)
        y = samples.y[inside]
        assert inside.sum() > 1000 and np.all(y >= lo) and np.all(y <= hi), lane.name
        np.testing.assert_allclose(samples.curvature[inside], 0.0, atol=1e-12)


def test_iso3888_2_peak_curvature_is_above_the_two_arc_bound() -> None:
    """Physics as for ISO 3888-1: a line straight in the entry and side lanes shifts by
    h = 2.910 m (w = 1.7 m) in L = 13.5 m, so no line peaks below 2 sin(2 atan(h/L))/L; the
    documented peak (docs/equations.md 2.8, 5 digits) and its 0.7 g speed on mu = 1."""
    path = make_path("iso3888_2_obstacle_avoidance", {})
    bands = {lane.name: (lo, hi) for lane, lo, hi in _iso_bands(path, 1.7)}
    h = bands["section_3"][0]
    assert h == pytest.approx(2.910, abs=1e-12)
    bound = 2.0 * math.sin(2.0 * math.atan2(h, 13.5)) / 13.5
    assert bound == pytest.approx(0.0610, abs=5e-5)
    peak = float(np.max(np.abs(path.sample(0.005).curvature)))
    assert peak > bound and peak == pytest.approx(0.10128, rel=1e-4)
    assert math.sqrt(0.7 * 9.81 / peak) == pytest.approx(8.23, abs=0.01)

def test_straight_and_sample() -> None:
    path = make_path("straight", {"length_m": 10.0})
    samples = path.sample(0.3)
    assert samples.s[0] == 0.0 and samples.s[-1] == pytest.approx(10.0)
    assert np.all(np.diff(samples.s) <= 0.3 + 1e-12)
    np.testing.assert_allclose(samples.x, samples.s, atol=1e-12)
    assert np.all(samples.y == 0.0) and np.all(samples.heading == 0.0)
    with pytest.raises(ValueError):
        path.sample(0.0)


def test_sample_headings_are_wrapped() -> None:
    path = make_path("circle", {"turns": 2.0})
    h = path.sample(1.0).heading
    assert np.all(h > -math.pi) and np.all(h <= math.pi)


# --- projection ---------------------------------------------------------------------------------


@pytest.mark.parametrize("path_type", ALL_TYPES)
def test_projection_of_offset_points_is_exact(path_type: str) -> None:
    path = make_path(path_type, {})
    for s in np.linspace(0.0, path.length, 173):
        for e in (-1.5, -0.01, 0.0, 0.4, 2.5):
            x, y = offset_point(path, s, e)
            for hint in (None, s + 0.5):
                proj = path.project(x, y, s_hint=hint)
                if path_type == "circle" and hint is None and not 1.0 < s < path.length - 1.0:
                    continue  # one full turn: the start and the end are the same point
                assert proj.lateral_offset == pytest.approx(e, abs=1e-9)
                assert proj.s == pytest.approx(s, abs=1e-8)
                assert (proj.x_ref, proj.y_ref) == pytest.approx(path.pose_at(s)[:2], abs=1e-9)


def test_offset_sign_left_positive() -> None:
    path = make_path("straight", {})
    assert path.project(10.0, 1.0).lateral_offset == pytest.approx(1.0)
    assert path.project(10.0, -1.0).lateral_offset == pytest.approx(-1.0)
    right_turn = make_path("circle_then_line", {})
    x, y, h = right_turn.pose_at(50.0)
    # the centre of a right turn is on the right: moving towards it gives e < 0
    assert right_turn.project(x + 0.5 * (0.0 - x), y + 0.5 * (-100.0 - y)).lateral_offset < 0.0


def test_heading_error_sign_and_wrap() -> None:
    path = make_path("circle_then_line", {})
    x, y, h = path.pose_at(40.0)
    assert path.project(x, y, h + 0.1).heading_error == pytest.approx(0.1)
    assert path.project(x, y, h - 0.2).heading_error == pytest.approx(-0.2)
    assert path.project(x, y, h + 2 * math.pi + 0.05).heading_error == pytest.approx(0.05)
    assert path.project(x, y, h + math.pi).heading_error == pytest.approx(math.pi)
    assert math.isnan(path.project(x, y).heading_error)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_projection_fields() -> None:
    path = make_path("circle_then_line", {"lead_in_m": 20.0})
    proj = path.project(*offset_point(path, 60.0, 1.0), heading=0.0)
    x, y, h = path.pose_at(60.0)
    assert (proj.s, proj.x_ref, proj.y_ref, proj.heading) == pytest.approx((60.0, x, y, h))
    assert proj.curvature == pytest.approx(-0.01)
    assert proj.heading_error == pytest.approx(wrap_angle(-h))


@pytest.mark.parametrize("path_type", ALL_TYPES)
def test_projection_is_continuous_along_a_sweep(path_type: str) -> None:
    """A point sweeping parallel to the path at a varying offset: e and psi have no jumps."""
    path = make_path(path_type, {})
    # a full circle starts where it ends: behind the start, the start extension and the end of
    # the circle are both foot points, so begin that sweep on the circle
    s_start = 0.5 if path_type == "circle" else -3.0
    s_true = np.linspace(s_start, path.length + 3.0, 20001)
    e_true = 1.2 * np.sin(s_true / 7.0)
    hint = None
    es, ss, hs = [], [], []
    for s, e in zip(s_true, e_true):
        proj = path.project(*offset_point(path, s, e), heading=0.3, s_hint=hint)
        hint = proj.s
        es.append(proj.lateral_offset)
        ss.append(proj.s)
        hs.append(proj.heading)
    es, ss = np.array(es), np.array(ss)
    np.testing.assert_allclose(es, e_true, atol=1e-9)
    np.testing.assert_allclose(ss, s_true, atol=1e-8)
    # a kink or a jump at a knot would show in the second differences
    np.testing.assert_allclose(np.diff(es, 2), np.diff(e_true, 2), atol=1e-10)
    step = s_true[1] - s_true[0]
    assert np.max(np.abs(np.diff(np.unwrap(hs)))) < 0.11 * step  # |rho| <= 0.1 1/m


def test_projection_sweep_across_knots_is_smooth() -> None:
    """A straight sweep through a curved path (not along it): e(t) is smooth at every knot."""
    path = make_path("circle", {"radius_m": 20.0})
    t = np.linspace(0.0, 1.0, 50001)
    xs, ys = 5.0 + 10.0 * t, -3.0 + 1.0 * t
    hint = None
    es = []
    for x, y in zip(xs, ys):
        proj = path.project(x, y, s_hint=hint)
        hint = proj.s
        es.append(proj.lateral_offset)
    es = np.array(es)
    exact = 20.0 - np.hypot(xs, ys - 20.0)  # left circle, centre (0, 20)
    np.testing.assert_allclose(es, exact, atol=1e-9)
    assert np.max(np.abs(np.diff(es, 2))) < 1e-7


def test_beyond_the_ends_the_path_extends_straight() -> None:
    path = make_path("circle_then_line", {"line_m": 10.0})
    x, y, h = path.pose_at(path.length)
    ahead = path.project(x + 5.0 * math.cos(h) - 1.0 * math.sin(h),
                         y + 5.0 * math.sin(h) + 1.0 * math.cos(h))
    assert ahead.s == pytest.approx(path.length + 5.0)
    assert ahead.lateral_offset == pytest.approx(1.0)
    assert ahead.curvature == 0.0
    behind = path.project(-4.0, 0.5)
    assert behind.s == pytest.approx(-4.0)
    assert behind.lateral_offset == pytest.approx(0.5)
    assert path.pose_at(-4.0) == pytest.approx((-4.0, 0.0, 0.0))


def test_hint_keeps_the_tracked_turn_on_a_multi_turn_circle() -> None:
    path = make_path("circle", {"radius_m": 30.0, "turns": 3.0})
    hint = 0.0
    for s in np.arange(0.0, path.length, 0.15):
        proj = path.project(*offset_point(path, s, 0.3), s_hint=hint)
        hint = proj.s
        assert proj.s == pytest.approx(s, abs=1e-8)


def test_far_hint_falls_back_or_converges() -> None:
    path = make_path("smooth_double_lane_change", {})
    x, y = offset_point(path, 120.0, -0.8)
    proj = path.project(x, y, s_hint=5.0)
    assert proj.s == pytest.approx(120.0, abs=1e-8)
    assert proj.lateral_offset == pytest.approx(-0.8, abs=1e-9)


@pytest.mark.parametrize("path_type", ALL_TYPES)
def test_projection_with_hint_is_fast(path_type: str) -> None:
    # "Fast" as a count of work, not a wall-clock time (a timing bound depends on the
    # machine and its load): with the previous s as hint, project() must stay local (never
    # the O(n) nearest-knot search over the ~1e3-4e3 knots) and converge like Newton, so
    # O(1) path evaluations per call (each a bisect and ~30 flops). From a hint ~0.1 m off
    # (the point spacing), quadratic convergence reaches the 1e-10 m step tolerance in <= 3
    # iterations (+ 1 final evaluation): measured <= 4 per call on every path type; 6 leaves
    # room for a step that lands near the stopping tolerance, while a global search (thousands
    # of distances) or a linearly converging iteration (~30) fails. The kernel behind
    # project() reports both counts.
    path = make_path(path_type, {})
    points = [offset_point(path, s, 0.3) for s in np.linspace(0.0, path.length, 4000)]
    hint, per_call = 0.0, []
    for x, y in points:
        *proj, evaluations, global_search = _project_kernel(path._table, x, y, 0.0, hint)
        assert not global_search
        assert proj[0] == path.project(x, y, 0.0, s_hint=hint).s
        hint = proj[0]
        per_call.append(evaluations)
    assert max(per_call) <= 6 and min(per_call) >= 2   # >= 1 Newton step + the final eval
    *_, global_search = _project_kernel(path._table, *points[0], 0.0, math.nan)
    assert global_search


# --- parameters ----------------------------------------------------------------------------------


def test_unknown_type_is_refused_with_allowed_types() -> None:
    with pytest.raises(PathParamError) as err:
        make_path("spiral", {})
    assert err.value.field == "type"
    assert "spiral" in str(err.value)
    for name in PATH_TYPES:
        assert name in str(err.value)


def test_unknown_parameter_is_refused_with_allowed_names() -> None:
    with pytest.raises(ValueError) as err:
        make_path("circle_then_line", {"radius": 100.0})
    message = str(err.value)
    assert err.value.field == "radius"
    assert "circle_then_line" in message and "radius_m" in message and "lead_in_m" in message


@pytest.mark.parametrize("params, field, allowed", [
    ({"radius_m": -1.0}, "radius_m", "[5, 10000] m"),
    ({"radius_m": "big"}, "radius_m", "[5, 10000] m"),
    ({"radius_m": True}, "radius_m", "[5, 10000] m"),
    ({"radius_m": math.nan}, "radius_m", "[5, 10000] m"),
    ({"direction": "up"}, "direction", "left, right"),
    ({"arc_angle_deg": 0.0}, "arc_angle_deg", "(0, 360] deg"),
])
def test_bad_parameter_values(params: dict, field: str, allowed: str) -> None:
    with pytest.raises(PathParamError) as err:
        make_path("circle_then_line", params)
    assert err.value.field == field
    assert field in str(err.value) and allowed in str(err.value)


def test_infeasible_lane_change_is_refused() -> None:
    with pytest.raises(PathParamError, match="shift_m"):
        make_path("clothoid_lane_change", {"shift_m": 15.0, "change_length_m": 10.0})
    with pytest.raises(PathParamError, match="shift_m"):
        make_path("clothoid_lane_change", {"shift_m": 0.0})


def test_bad_lane_width_and_params_type() -> None:
    with pytest.raises(PathParamError, match="lane_width_m"):
        make_path("straight", {}, lane_width_m=0.0)
    with pytest.raises(PathParamError, match="params"):
        make_path("straight", [("length_m", 3.0)])  # type: ignore[arg-type]


def test_integers_are_accepted_for_floats() -> None:
    path = make_path("straight", {"length_m": 12})
    assert path.length == pytest.approx(12.0)
    assert isinstance(path.params.length_m, float)


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_common.paths; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def _eval_readable(path, s: float) -> tuple[float, float, float, float]:
    """The numpy form of the evaluation (Path._eval_array) at one arc length."""
    return tuple(float(a[0]) for a in path._eval_array(np.array([s])))


def _reference_project(path, x: float, y: float, heading: float | None,
                       s_hint: float | None):
    """The projection in its readable form: Newton steps through the numpy evaluation
    (_eval_array), from s_hint or, when that is missing or does not converge, from the nearest
    knot (numpy argmin over the knot table), then Projection(...) with wrap_angle."""
    from ftc_common import paths as P

    def newton(s: float) -> tuple[float, bool]:
        for _ in range(P._NEWTON_MAX_ITER):
            px, py, th, k = _eval_readable(path, s)
            c, sn = math.cos(th), math.sin(th)
            dx, dy = x - px, y - py
            step = (dx * c + dy * sn) / max(1.0 - k * (-dx * sn + dy * c), P._MIN_FRENET_DENOM)
            step = min(max(step, -P._NEWTON_MAX_STEP), P._NEWTON_MAX_STEP)
            s += step
            if abs(step) < P._NEWTON_TOL:
                return s, True
        return s, False

    converged = False
    if s_hint is not None and math.isfinite(s_hint):
        s, converged = newton(s_hint)
    if not converged:
        knots = path.knots()
        s, _ = newton(float(knots.s[int(np.argmin((knots.x - x) ** 2 + (knots.y - y) ** 2))]))
    px, py, th, k = _eval_readable(path, s)
    e = -(x - px) * math.sin(th) + (y - py) * math.cos(th)
    psi = math.nan if heading is None else wrap_angle(heading - th)
    return P.Projection(s, px, py, wrap_angle(th), k, e, psi)


def _same(a: tuple, b: tuple) -> bool:
    """Equal floats, NaN equal to NaN."""
    return all(u == v or (math.isnan(u) and math.isnan(v)) for u, v in zip(a, b))


@pytest.mark.parametrize("path_type", ALL_TYPES)
def test_eval_kernel_is_the_numpy_form(path_type: str) -> None:
    # _eval (the compiled kernel) and _eval_array (numpy) do the same IEEE operations in the
    # same order on the same tables (cos/sin of the knot headings from numpy, no fastmath):
    # equal to the last bit, at the knots, between them and on both straight extensions
    path = make_path(path_type)
    s_knots = path.knots().s
    s = np.concatenate([s_knots, s_knots[:-1] + 0.37 * np.diff(s_knots),
                        [-25.0, -1e-9, 0.0, path.length, path.length + 1e-9, path.length + 25.0]])
    readable = path._eval_array(s)
    for i, si in enumerate(s.tolist()):
        assert path._eval(si) == tuple(float(a[i]) for a in readable)


@pytest.mark.parametrize("path_type", ALL_TYPES + ["circle, 3 turns"])
def test_project_is_bit_identical_to_the_readable_form(path_type: str) -> None:
    # the compiled projection (_project_kernel) and the readable one above agree to the last
    # bit (same operations in the same order, IEEE without fastmath, math.cos/sin and the
    # floored % of Python in both), on both sides of the path, beyond both ends, with a good
    # hint, a far one (which may fall back to the global start), none and a non-finite one;
    # and the __init__-free Projection equals a normally built one
    import dataclasses

    path = (make_path("circle", {"radius_m": 20.0, "turns": 3.0}) if path_type.endswith("turns")
            else make_path(path_type))
    rng = np.random.default_rng(4)
    for i in range(400):
        s = float(rng.uniform(-20.0, path.length + 20.0))
        x, y = offset_point(path, s, float(rng.uniform(-3.0, 3.0)))
        hint = (s + float(rng.uniform(-0.5, 0.5)), s + float(rng.uniform(-80.0, 80.0)), None,
                math.inf)[i % 4]
        heading = None if i % 5 == 4 else float(rng.uniform(-4.0, 4.0))
        ref = _reference_project(path, x, y, heading, hint)
        got = path.project(x, y, heading, s_hint=hint)
        assert _same(dataclasses.astuple(got), dataclasses.astuple(ref))
        if heading is not None:
            assert got == ref and dataclasses.replace(got) == got
        assert set(vars(got)) == {f.name for f in dataclasses.fields(got)}
