"""The reference path on the wire (nav_msgs/Path) and back (docs/equations.md 1.12). Pure.

A path goes out as its own knots (:meth:`ftc_common.paths.Path.knots`: about every 0.1 m,
positions and tangent headings as planar quaternions; where the curvature jumps, e.g. arc ->
line, the knot is sent twice) and comes back as a :class:`ftc_common.paths.Path` through
:func:`path_from_poses`, which needs nothing but the poses, so a planner's nav_msgs/Path
(any spacing, no duplicates) is read the same way:

* arc length of each pose interval from its chord c and heading change d: ``c (d/2) /
  sin(d/2)`` (exact for lines and circular arcs; for a clothoid interval of 0.1 m at the
  shipped paths' curvature rates the error is below 1e-12 m);
* curvature at each pose interpolated linearly (in s) between the mean curvatures ``d / ds``
  of the two intervals beside it (exact where the curvature is linear in s: lines, arcs,
  clothoids), extrapolated from the last two intervals at the path's ends and on each side of
  a repeated pose (a curvature jump);
* between poses the :class:`~ftc_common.paths.Path` interpolant (cubic Hermite positions with
  the pose headings as tangents, cubic Hermite heading with the curvatures as slopes).

Poses whose orientations are all the identity (a path published without headings) get their
headings from the positions (direction of each chord, averaged at interior poses). A path
that cannot be followed is refused with :class:`PathFromPosesError` (one sentence naming the
pose): fewer than two distinct poses, a non-finite value, a pose turning on the spot, a pose
heading more than :data:`MAX_HEADING_DISAGREEMENT` away from the direction to the next pose
(a reversed or unordered path), or a heading change of more than 90 deg between poses.

``fill_path_message`` / ``poses_from_message`` duck-type the message (an rclpy message, a
rosbags one or a ``types.SimpleNamespace`` tree with the same field names), as sim_io does.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ftc_common.paths import Path

FloatArray = NDArray[np.float64]

#: [rad] a pose whose heading is this far from the direction to the next one is refused (a
#: circular arc's chord runs at the mean of its end headings, so on any drivable path sampled
#: every few metres the two differ by far less)
MAX_HEADING_DISAGREEMENT = math.radians(30.0)
#: [rad] the largest heading change between neighbouring poses (beyond it the interval's
#: shape is ambiguous)
MAX_HEADING_STEP = 0.5 * math.pi
#: [m] poses closer than this are one point (a repeated pose: a curvature jump)
SAME_POINT_M = 1e-9


class PathFromPosesError(ValueError):
    """A published path that cannot be followed (the message names the pose)."""


class PathPoses(NamedTuple):
    """Planar poses of a path: positions [m] and headings [rad], in path order."""

    x: FloatArray
    y: FloatArray
    heading: FloatArray


def poses_of_path(path: Path) -> PathPoses:
    """The poses a :class:`Path` is published as: its knots (a curvature jump's twice)."""
    knots = path.knots()
    return PathPoses(knots.x, knots.y, knots.heading)


def fill_path_message(msg: Any, poses: PathPoses, new_pose: Callable[[], Any],
                      frame_id: str = "map") -> Any:
    """Fill nav_msgs/Path ``msg`` (header frame ``frame_id``; stamp: the caller's) with one
    PoseStamped per pose, each made by ``new_pose()`` and stamped with the path's header
    stamp; heading as the quaternion z = sin(psi/2), w = cos(psi/2)."""
    msg.header.frame_id = frame_id
    stamp = msg.header.stamp
    out = []
    for x, y, h in zip(poses.x.tolist(), poses.y.tolist(), poses.heading.tolist()):
        pose = new_pose()
        pose.header.frame_id, pose.header.stamp = frame_id, stamp
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y = x, y
        q.z, q.w = math.sin(h / 2), math.cos(h / 2)
        out.append(pose)
    msg.poses = out
    return msg


def poses_from_message(msg: Any) -> tuple[PathPoses, bool]:
    """(poses, has_headings) of a nav_msgs/Path: positions, and headings 2 atan2(z, w) of the
    orientations (planar); ``has_headings`` is False when every orientation is the identity."""
    n = len(msg.poses)
    values = np.empty((n, 4))
    for i, stamped in enumerate(msg.poses):
        p, q = stamped.pose.position, stamped.pose.orientation
        values[i] = (p.x, p.y, q.z, q.w)
    z, w = values[:, 2], values[:, 3]
    has_headings = bool(np.any(z != 0.0) or np.any(w != 1.0))
    return PathPoses(values[:, 0], values[:, 1], 2.0 * np.arctan2(z, w)), has_headings


#: the last few messages rebuilt, with their paths (by identity: a message is not changed
#: once published; the headless runner hands every run of a scenario the same one)
_REBUILT: list[tuple[Any, Path]] = []
_REBUILT_KEEP = 8


def path_from_message(msg: Any) -> Path:
    """The :class:`Path` a nav_msgs/Path describes (:func:`path_from_poses`); the same message
    object again gives the same (immutable) Path without rebuilding it."""
    for seen, path in _REBUILT:
        if seen is msg:
            return path
    poses, has_headings = poses_from_message(msg)
    path = path_from_poses(poses.x, poses.y, poses.heading if has_headings else None)
    _REBUILT.append((msg, path))
    del _REBUILT[:-_REBUILT_KEEP]
    return path


def _chord_headings(x: FloatArray, y: FloatArray) -> FloatArray:
    """Headings from the positions alone: each chord's direction, averaged (as unit vectors)
    over the two chords beside an interior pose."""
    angles = np.arctan2(np.diff(y), np.diff(x))
    c, s = np.cos(angles), np.sin(angles)
    cx = np.concatenate(([c[0]], c[:-1] + c[1:], [c[-1]]))
    sx = np.concatenate(([s[0]], s[:-1] + s[1:], [s[-1]]))
    return np.arctan2(sx, cx)


def _arc_over_chord(d: FloatArray) -> FloatArray:
    """(d/2) / sin(d/2): arc length over chord of a circular arc turning by d (1 at d = 0)."""
    half = 0.5 * np.abs(d)
    safe = np.where(half > 1e-4, half, 1.0)
    return np.where(half > 1e-4, half / np.sin(safe), 1.0 + half * half / 6.0)


def _knot_curvatures(ds: FloatArray, mean_k: FloatArray, jump: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(curvature at the start, curvature at the end) of every interval: linear in s through
    the mean curvatures of neighbouring intervals of the same piece (a piece ends at the
    path's ends and at a repeated pose, ``jump``)."""
    n = ds.size
    h, k = ds, mean_k
    pad = np.concatenate
    hp, kp = pad(([1.0], h[:-1])), pad(([0.0], k[:-1]))      # the previous interval's
    hn, kn = pad((h[1:], [1.0])), pad((k[1:], [0.0]))        # the next interval's
    prev_ok = pad(([False], ~jump[:-1])) & ~jump
    next_ok = pad((~jump[1:], [False])) & ~jump
    inner_start = (kp * h + k * hp) / (h + hp)
    inner_end = (kn * h + k * hn) / (h + hn)
    start = np.where(prev_ok, inner_start,
                     np.where(next_ok, k - (kn - k) * h / (h + hn), k))
    end = np.where(next_ok, inner_end,
                   np.where(prev_ok, k + (k - kp) * h / (h + hp), k))
    start[jump], end[jump] = 0.0, 0.0
    assert start.shape == (n,)
    return start, end


def path_from_poses(x: Any, y: Any, heading: Any | None = None,
                    lane_width: float | None = None) -> Path:
    """A :class:`Path` through the poses (module docstring); ``heading`` None: from the
    positions. PathFromPosesError for a path that cannot be followed."""
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if x.size != y.size:
        raise PathFromPosesError(f"the path has {x.size} x and {y.size} y values")
    if x.size < 2:
        raise PathFromPosesError(f"the path has {x.size} pose(s); at least two are needed")
    bad = np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))
    if bad.size:
        raise PathFromPosesError(f"pose {bad[0]} of the path has a non-finite position")
    chord = np.hypot(np.diff(x), np.diff(y))
    if heading is None:
        keep = np.concatenate(([True], chord > SAME_POINT_M))
        if keep.sum() < 2:
            raise PathFromPosesError("the path's poses are all at one point")
        x, y = x[keep], y[keep]
        heading = _chord_headings(x, y)
        chord = np.hypot(np.diff(x), np.diff(y))
    heading = np.asarray(heading, dtype=float).ravel()
    if heading.size != x.size:
        raise PathFromPosesError(f"the path has {x.size} positions and {heading.size} headings")
    bad = np.flatnonzero(~np.isfinite(heading))
    if bad.size:
        raise PathFromPosesError(f"pose {bad[0]} of the path has a non-finite orientation")
    th = np.unwrap(heading)
    d = np.diff(th)
    jump = chord <= SAME_POINT_M
    spin = np.flatnonzero(jump & (np.abs(d) > 1e-9))
    if spin.size:
        i = int(spin[0])
        raise PathFromPosesError(f"poses {i} and {i + 1} of the path are at one point with "
                                 f"headings {math.degrees(d[i]):.1f} deg apart (a turn on the spot)")
    steep = np.flatnonzero(~jump & (np.abs(d) > MAX_HEADING_STEP))
    if steep.size:
        i = int(steep[0])
        raise PathFromPosesError(f"the path turns {math.degrees(d[i]):.0f} deg between poses {i} "
                                 f"and {i + 1} (at most {math.degrees(MAX_HEADING_STEP):.0f} deg "
                                 "between neighbouring poses)")
    direction = np.arctan2(np.diff(y), np.diff(x))
    off = np.abs((direction - th[:-1] + math.pi) % (2.0 * math.pi) - math.pi)
    wrong = np.flatnonzero(~jump & (off > MAX_HEADING_DISAGREEMENT))
    if wrong.size:
        i = int(wrong[0])
        raise PathFromPosesError(
            f"pose {i} of the path heads {math.degrees(off[i]):.0f} deg away from the direction "
            f"to pose {i + 1} (more than {math.degrees(MAX_HEADING_DISAGREEMENT):.0f} deg: a "
            "reversed or unordered path?)")
    ds = np.where(jump, 0.0, chord * _arc_over_chord(d))
    if not ds.sum() > 0.0:
        raise PathFromPosesError("the path's poses are all at one point")
    mean_k = np.where(jump, 0.0, d / np.where(jump, 1.0, ds))
    k_start, k_end = _knot_curvatures(ds, mean_k, jump)
    k = np.concatenate((k_start, [k_end[-1]]))
    # a knot's curvature is its following interval's start, except before a jump (the end of
    # the interval before it) and at the end of the path
    before_jump = np.flatnonzero(jump)
    k[before_jump] = np.where(before_jump > 0, k_end[np.maximum(before_jump - 1, 0)], k[before_jump])
    after_jump = before_jump + 1
    k[after_jump] = np.where(after_jump < ds.size, k_start[np.minimum(after_jump, ds.size - 1)],
                             k_end[np.minimum(after_jump - 1, ds.size - 1)])
    s = np.concatenate(([0.0], np.cumsum(ds)))
    kwargs = {} if lane_width is None else {"lane_width": float(lane_width)}
    return Path(s, x, y, th, k, path_type="from_poses", **kwargs)


def path_measurement_fields(proj: Any, speed: float, reference_speed: float) -> dict[str, float]:
    """The fields of an ftc_msgs/PathMeasurement (header aside) of a path projection
    (:class:`ftc_common.paths.Projection`), the longitudinal speed and the reference speed:
    one conversion for the path tracker's sensed measurement and the simulator's ground truth."""
    return {"lateral_offset": proj.lateral_offset, "heading_error": proj.heading_error,
            "curvature": proj.curvature, "arc_length": proj.s,
            "longitudinal_speed": float(speed), "reference_speed": float(reference_speed),
            "reference_x": proj.x_ref, "reference_y": proj.y_ref, "reference_heading": proj.heading}


class PathOfMessage:
    """The :class:`Path` of the newest nav_msgs/Path message, rebuilt only when another
    message object comes (a stage's latched input is the same object until a new path is
    published), so a step can call it every period; a path that cannot be followed raises
    its PathFromPosesError again for as long as that message is the newest."""

    def __init__(self) -> None:
        self.message: Any = None
        self.path: Path | None = None
        self._error: PathFromPosesError | None = None

    def __call__(self, message: Any) -> Path:
        if message is not self.message:
            self.message, self.path, self._error = message, None, None
            try:
                self.path = path_from_message(message)
            except PathFromPosesError as err:
                self._error = err
        if self._error is not None:
            raise PathFromPosesError(str(self._error))
        return self.path
