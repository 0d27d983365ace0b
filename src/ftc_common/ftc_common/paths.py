"""Reference paths with arc-length parameterisation and projection (numpy and numba, no rclpy).

Conventions (docs/equations.md section 0 and 1.3): map frame x east/forward, y left; every path
starts at the origin heading along +x. Curvature ``rho > 0`` turns left; lateral offset
``e > 0`` when the point is LEFT of the path; heading error ``psi = psi_h - psi_d`` wrapped to
(-pi, pi], > 0 when the vehicle points left of the tangent. ``psi_d`` (tangent heading) and
``rho`` at the projection point are what eqs 8-11 (1.3, 1.4) consume; the exact Serret-Frenet
terms ``1 - rho*e`` (1.3, plant form) follow from the same quantities.

Representation: every path is a table of knots (s, x, y, heading, curvature) computed once,
about :data:`KNOT_SPACING` apart, with a knot at every piece boundary (two knots with the same
``s`` where the curvature jumps, e.g. arc -> line). Curvature is analytic at the knots (lines,
arcs, clothoids: heading integrated in closed form; the tanh double lane change: analytic
derivatives of Y(X)) and positions are integrated with 5-point Gauss-Legendre quadrature per
knot interval. Between knots, x and y are cubic Hermite in s (end tangents = unit heading
vectors), the heading is cubic Hermite (end slopes = curvature; exact for clothoids) and the
curvature is linear (exact for clothoids). Beyond both ends the path continues straight along
the end tangent (curvature 0).

Projection (:meth:`Path.project`) is a Newton iteration on the foot-point condition
``(p - r(s)) . t(s) = 0`` with the Frenet step ``ds = (p - r).t / (1 - rho*e)``; it starts
from ``s_hint`` (O(1): a few interpolations, no search over the table) or, without a hint, from
the nearest knot (one pass over the table). Because the interpolant is C1, ``e`` and ``psi``
are smooth across knots. Evaluation and projection run as compiled numba kernels on the knot
table (``_eval_kernel``, ``_newton_kernel``, ``_project_kernel``, callable from other compiled
code); :meth:`Path._eval_array` is the readable numpy form they are tested against.

Path types (:func:`make_path`, parameters in the ``*Params`` dataclasses below):

* ``straight``;
* ``clothoid_lane_change``: seed 000 case 1 (docs/equations.md 1.10, 4.1 item 13);
* ``circle_then_line``: seed 000 case 2 (docs/equations.md 1.10);
* ``smooth_double_lane_change``: Falcone et al. tanh double lane change (docs/equations.md 2.8);
* ``iso3888_double_lane_change``: ISO 3888-1:2018 track, by default its gentlest line aligned
  in the cone lanes (docs/equations.md 2.8), see :class:`Iso3888Params`;
* ``iso3888_2_obstacle_avoidance``: ISO 3888-2:2011 track and the same kind of line
  (docs/equations.md 2.8), see :class:`Iso3888_2Params`;
* ``circle``: constant radius, full turns (steady-state circle).

Lane geometry: :attr:`Path.lanes` lists axis-aligned :class:`Lane` sections where the road has
discrete lanes (straight: one; lane change: the initial and the target lane; ISO track: the
cone lanes); elsewhere the lane is the corridor ``|e| <= Path.lane_width / 2`` around the path
(docs/equations.md 2.2 road-exit check).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Final, NamedTuple

from numba import njit
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Target knot spacing along the path [m]. Between knots the Hermite interpolant is within
#: 1e-9 m of the exact geometry for |rho| <= 0.1 1/m (R = 10 m: 3e-10 m), far below sensor noise.
KNOT_SPACING: Final[float] = 0.1
#: Default lane width [m] (docs/equations.md 2.2: W_lane = 3.5 m).
DEFAULT_LANE_WIDTH: Final[float] = 3.5

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)
_NEWTON_TOL: Final[float] = 1e-10     # [m] Newton step below which the foot point is accepted
_NEWTON_MAX_ITER: Final[int] = 40
_NEWTON_MAX_STEP: Final[float] = 20.0  # [m] per iteration, keeps far-away starts stable
_MIN_FRENET_DENOM: Final[float] = 0.2  # floor of 1 - rho*e (point near a centre of curvature)


from ftc_common.angles import wrap_angle  # noqa: E402,F401 (the one convention; re-exported)


# --- public value types ----------------------------------------------------------------------


class PathPose(NamedTuple):
    """Point of the path at arc length s: position [m] and tangent heading psi_d [rad]."""

    x: float
    y: float
    heading: float


@dataclass(frozen=True)
class Projection:
    """Foot point of a query point on the path (docs/equations.md 1.3 quantities).

    ``heading`` is psi_d and ``curvature`` is rho at the foot point; ``lateral_offset`` is e
    (> 0 left of the path); ``heading_error`` is psi = wrap(psi_h - psi_d) (> 0 pointing left),
    NaN when no vehicle heading was given. Angles wrapped to (-pi, pi].
    """

    s: float               # [m] arc length of the foot point (< 0 or > length: on an extension)
    x_ref: float           # [m]
    y_ref: float           # [m]
    heading: float         # [rad] psi_d
    curvature: float       # [1/m] rho
    lateral_offset: float  # [m] e
    heading_error: float   # [rad] psi


@dataclass(frozen=True)
class PathSamples:
    """Arrays along the path (e.g. for a nav_msgs/Path); headings wrapped to (-pi, pi]."""

    s: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    curvature: FloatArray


@dataclass(frozen=True)
class Lane:
    """A straight lane (or cone-lane section) along the map x axis.

    Covers ``x_start <= x <= x_end``; its centre line is ``y = y_centre`` and it is ``width``
    wide. Paths whose lanes are not axis-aligned (circles) have no Lane objects: their lane is
    the corridor ``|e| <= lane_width / 2`` around the path itself.
    """

    name: str
    x_start: float   # [m]
    x_end: float     # [m]
    y_centre: float  # [m]
    width: float     # [m]

    @property
    def y_left(self) -> float:
        """Left boundary y [m]."""
        return self.y_centre + 0.5 * self.width

    @property
    def y_right(self) -> float:
        """Right boundary y [m]."""
        return self.y_centre - 0.5 * self.width

    def contains(self, x: float, y: float) -> bool:
        """True if (x, y) lies inside the lane (boundaries included)."""
        return self.x_start <= x <= self.x_end and self.y_right <= y <= self.y_left


class PathParamError(ValueError):
    """Invalid path type or parameter. ``field`` is ``"type"`` or the parameter name."""

    def __init__(self, path_type: str, field_name: str, problem: str) -> None:
        self.path_type = path_type
        self.field = field_name
        self.problem = problem
        super().__init__(f"path {path_type!r}: {field_name}: {problem}")


# --- the path ----------------------------------------------------------------------------------


class Path:
    """A planar reference path given by knots (s, x, y, heading, curvature).

    ``s`` must start at 0 and be non-decreasing (equal neighbours mark a curvature jump);
    ``heading`` must be continuous (unwrapped). Usually built by :func:`make_path`.
    """

    def __init__(self, s: FloatArray, x: FloatArray, y: FloatArray, heading: FloatArray,
                 curvature: FloatArray, *, path_type: str = "custom", params: Any = None,
                 lanes: tuple[Lane, ...] = (), lane_width: float = DEFAULT_LANE_WIDTH) -> None:
        arrays = [np.asarray(a, dtype=float) for a in (s, x, y, heading, curvature)]
        n = arrays[0].size
        if n < 2 or any(a.shape != (n,) for a in arrays):
            raise ValueError("path knots: s, x, y, heading, curvature must be 1-D, "
                             "of the same length >= 2")
        if arrays[0][0] != 0.0 or np.any(np.diff(arrays[0]) < 0.0) or arrays[0][-1] <= 0.0:
            raise ValueError("path knots: s must start at 0, be non-decreasing and end > 0")
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError("path knots must be finite")
        self._s, self._x, self._y, self._th, self._k = arrays
        self.path_type = path_type
        self.params = params
        self.lanes = lanes
        self.lane_width = lane_width
        # The kernels' copy of the knots, one contiguous (7, n) float64 array (rows _S.._SIN):
        # one array argument per call. cos/sin of the knot headings come from numpy, as
        # _eval_array's do, so both evaluations use the same tangent tables.
        self._table = np.ascontiguousarray(np.vstack(
            (self._s, self._x, self._y, self._th, self._k, np.cos(self._th), np.sin(self._th))))
        self._length = float(self._s[-1])
        self._n = n

    def __repr__(self) -> str:
        return f"Path({self.path_type!r}, length={self.length:.3f} m, params={self.params!r})"

    @property
    def length(self) -> float:
        """Arc length of the path [m] (the straight extensions are not counted)."""
        return self._length

    # --- evaluation ------------------------------------------------------------------------

    def _eval(self, s: float) -> tuple[float, float, float, float]:
        """(x, y, unwrapped heading, curvature) at arc length s, extensions included
        (:func:`_eval_kernel`)."""
        return _eval_kernel(self._table, float(s))

    def _eval_array(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Vectorised :meth:`_eval` (unwrapped heading)."""
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, self._n - 2)
        h = self._s[i + 1] - self._s[i]
        t = np.where(h > 0.0, (s - self._s[i]) / np.where(h > 0.0, h, 1.0), 1.0)
        h00, h10, h01, h11 = _hermite_basis(t)
        h10, h11 = h10 * h, h11 * h
        c, sn = np.cos(self._th), np.sin(self._th)
        x = h00 * self._x[i] + h10 * c[i] + h01 * self._x[i + 1] + h11 * c[i + 1]
        y = h00 * self._y[i] + h10 * sn[i] + h01 * self._y[i + 1] + h11 * sn[i + 1]
        th = h00 * self._th[i] + h10 * self._k[i] + h01 * self._th[i + 1] + h11 * self._k[i + 1]
        k = self._k[i] + t * (self._k[i + 1] - self._k[i])
        for end, mask in ((0, s < 0.0), (self._n - 1, s > self._s[-1])):
            d = s[mask] - self._s[end]
            x[mask] = self._x[end] + d * c[end]
            y[mask] = self._y[end] + d * sn[end]
            th[mask] = self._th[end]
            k[mask] = 0.0
        return x, y, th, k

    def pose_at(self, s: float) -> PathPose:
        """Position and tangent heading (wrapped) at arc length s [m]; straight beyond the ends."""
        x, y, th, _ = self._eval(float(s))
        return PathPose(x, y, wrap_angle(th))

    def curvature_at(self, s: float) -> float:
        """Curvature rho [1/m] at arc length s (> 0 turning left; 0 beyond the ends)."""
        return self._eval(float(s))[3]

    def sample(self, ds: float = 0.5) -> PathSamples:
        """Samples every ``ds`` metres from 0 to :attr:`length` (both ends included)."""
        if not ds > 0.0:
            raise ValueError(f"sample spacing ds must be > 0 m, got {ds}")
        n = max(int(math.ceil(self.length / ds - 1e-9)), 1)
        s = np.linspace(0.0, self.length, n + 1)
        x, y, th, k = self._eval_array(s)
        return PathSamples(s, x, y, np.pi - np.mod(np.pi - th, 2.0 * np.pi), k)

    def knots(self) -> PathSamples:
        """The knot table itself (a curvature jump's knot twice); headings wrapped to (-pi, pi]."""
        th = self._th
        return PathSamples(self._s.copy(), self._x.copy(), self._y.copy(),
                           np.pi - np.mod(np.pi - th, 2.0 * np.pi), self._k.copy())

    # --- projection ------------------------------------------------------------------------

    def project(self, x: float, y: float, heading: float | None = None,
                s_hint: float | None = None) -> Projection:
        """Foot point of (x, y) on the path and the path-following errors of docs/equations.md 1.3.

        ``heading`` is the vehicle heading psi_h [rad] (for ``heading_error``; NaN if None).
        ``s_hint`` (e.g. the previous step's ``s``) makes the search local and O(1) and keeps
        the tracked branch on self-overlapping paths (several circle turns); without it the
        nearest knot of the whole table is the start. If the local search does not converge,
        the global start is used (:func:`_project_kernel`).
        """
        s, px, py, th, k, e, psi, _, _ = _project_kernel(
            self._table, float(x), float(y), math.nan if heading is None else float(heading),
            math.nan if s_hint is None else float(s_hint))
        # Projection(s, px, py, th, k, e, psi) without the frozen __init__'s per-field
        # object.__setattr__ (built two or three times per control period): its __dict__ is
        # exactly its fields (checked by the tests against the dataclass __init__)
        out = _new_projection(Projection)
        _set_attr(out, '__dict__', {'s': s, 'x_ref': px, 'y_ref': py, 'heading': th,
                                    'curvature': k, 'lateral_offset': e, 'heading_error': psi})
        return out

    def _nearest_knot(self, x: float, y: float) -> float:
        """s of the knot nearest to (x, y) (:func:`_nearest_knot_kernel`)."""
        return _nearest_knot_kernel(self._table, float(x), float(y))

    def _newton(self, x: float, y: float, s: float,
                converge_or_keep: bool = False) -> float | None:
        """Foot-point Newton iteration from s; None if it does not converge (or the last s)."""
        s, converged, _ = _newton_kernel(self._table, float(x), float(y), float(s))
        return s if converged or converge_or_keep else None

    # --- lanes -------------------------------------------------------------------------------

    def lanes_at(self, x: float) -> tuple[Lane, ...]:
        """The :attr:`lanes` that cover map abscissa x (empty for paths without lanes)."""
        return tuple(lane for lane in self.lanes if lane.x_start <= x <= lane.x_end)


_new_projection = object.__new__
_set_attr = object.__setattr__


def _hermite_basis(t: Any) -> tuple[Any, Any, Any, Any]:
    """Cubic Hermite basis h00, h10, h01, h11 at t in [0, 1] (floats or arrays)."""
    t2 = t * t
    t3 = t2 * t
    return 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2


# --- compiled kernels (docs/equations.md 1.3) -------------------------------------------------
# They take Path._table, the knots as one contiguous (7, n) float64 array with these rows, and
# are callable from other numba code (a fused period loop). Same operations, in the same order,
# as the readable forms (_hermite_basis, _eval_array): IEEE results, no fastmath.

_S, _X, _Y, _TH, _K, _COS, _SIN = range(7)


@njit(cache=True)
def _eval_kernel(table: FloatArray, s: float) -> tuple[float, float, float, float]:
    """(x, y, unwrapped heading, curvature) at arc length s: cubic Hermite x, y (tangents = unit
    headings) and heading (slopes = curvatures), linear curvature between knots, straight
    beyond both ends (module docstring)."""
    n = table.shape[1]
    if s < 0.0 or s > table[_S, n - 1]:
        j = 0 if s < 0.0 else n - 1
        d = s - table[_S, j]
        return (table[_X, j] + d * table[_COS, j], table[_Y, j] + d * table[_SIN, j],
                table[_TH, j], 0.0)
    lo, hi = 0, n              # bisect.bisect_right: also where s is NaN (lo = n)
    while lo < hi:
        mid = (lo + hi) // 2
        if s < table[_S, mid]:
            hi = mid
        else:
            lo = mid + 1
    i = min(max(lo - 1, 0), n - 2)
    j = i + 1
    s_i = table[_S, i]
    h = table[_S, j] - s_i
    if h <= 0.0:  # s == length and the table ends with a curvature jump
        return table[_X, j], table[_Y, j], table[_TH, j], table[_K, j]
    t = (s - s_i) / h
    # _hermite_basis(t) inlined (same expressions), h10 and h11 scaled by h
    t2 = t * t
    t3 = t2 * t
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = (t3 - 2.0 * t2 + t) * h
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = (t3 - t2) * h
    k_i = table[_K, i]
    x = h00 * table[_X, i] + h10 * table[_COS, i] + h01 * table[_X, j] + h11 * table[_COS, j]
    y = h00 * table[_Y, i] + h10 * table[_SIN, i] + h01 * table[_Y, j] + h11 * table[_SIN, j]
    th = h00 * table[_TH, i] + h10 * k_i + h01 * table[_TH, j] + h11 * table[_K, j]
    k = k_i + t * (table[_K, j] - k_i)
    return x, y, th, k


@njit(cache=True)
def _newton_kernel(table: FloatArray, x: float, y: float, s: float) -> tuple[float, bool, int]:
    """Foot-point Newton iteration on (p - r(s)).t(s) = 0 from s with the Frenet step
    ds = (p - r).t / max(1 - rho*e, _MIN_FRENET_DENOM), clipped to +-_NEWTON_MAX_STEP:
    (s, converged, path evaluations); not converged: the last s."""
    for it in range(_NEWTON_MAX_ITER):
        px, py, th, k = _eval_kernel(table, s)
        c, sn = math.cos(th), math.sin(th)
        dx, dy = x - px, y - py
        along = dx * c + dy * sn
        e = -dx * sn + dy * c
        step = along / max(1.0 - k * e, _MIN_FRENET_DENOM)
        step = min(max(step, -_NEWTON_MAX_STEP), _NEWTON_MAX_STEP)
        s += step
        if abs(step) < _NEWTON_TOL:
            return s, True, it + 1
    return s, False, _NEWTON_MAX_ITER


@njit(cache=True)
def _nearest_knot_kernel(table: FloatArray, x: float, y: float) -> float:
    """s of the knot nearest to (x, y); ties and NaN distances as numpy.argmin (the first)."""
    best = (table[_X, 0] - x) ** 2 + (table[_Y, 0] - y) ** 2
    index = 0
    if best != best:
        return table[_S, 0]
    for i in range(1, table.shape[1]):
        d2 = (table[_X, i] - x) ** 2 + (table[_Y, i] - y) ** 2
        if not d2 >= best:
            best, index = d2, i
            if d2 != d2:
                break
    return table[_S, index]


@njit(cache=True)
def _project_kernel(table: FloatArray, x: float, y: float, heading: float, s_hint: float
                    ) -> tuple[float, float, float, float, float, float, float, int, bool]:
    """:meth:`Path.project` on floats (docs/equations.md 1.3): Newton from s_hint when it is
    finite, else (or if that does not converge) from the nearest knot, keeping its last s.
    Returns (s, x_ref, y_ref, psi_d wrapped, rho, e, psi = wrap(heading - psi_d), path
    evaluations, global search used); heading NaN (none) gives psi NaN."""
    evaluations = 0
    converged = False
    s = s_hint
    if math.isfinite(s_hint):
        s, converged, count = _newton_kernel(table, x, y, s_hint)
        evaluations += count
    global_search = not converged
    if global_search:
        s, _, count = _newton_kernel(table, x, y, _nearest_knot_kernel(table, x, y))
        evaluations += count
    px, py, th, k = _eval_kernel(table, s)
    c, sn = math.cos(th), math.sin(th)
    e = -(x - px) * sn + (y - py) * c
    two_pi = 2.0 * math.pi
    # ftc_common.angles.wrap_angle inlined (same expression; % as Python's, floored)
    psi = math.pi - (math.pi - (heading - th)) % two_pi
    return (s, px, py, math.pi - (math.pi - th) % two_pi, k, e, psi, evaluations + 1,
            global_search)


# --- building knot tables ----------------------------------------------------------------------


class _Builder:
    """Appends curvature-defined pieces (line, arc, clothoid) to a knot table."""

    def __init__(self) -> None:
        self.s = [np.zeros(1)]
        self.x = [np.zeros(1)]
        self.y = [np.zeros(1)]
        self.th = [np.zeros(1)]
        self.k = [np.zeros(1)]

    def _end(self) -> tuple[float, float, float, float, float]:
        return (float(self.s[-1][-1]), float(self.x[-1][-1]), float(self.y[-1][-1]),
                float(self.th[-1][-1]), float(self.k[-1][-1]))

    def piece(self, length: float, k0: float, k1: float) -> None:
        """Clothoid of ``length`` with curvature linear from k0 to k1 (line: 0, 0; arc: k, k)."""
        if length <= 0.0:
            return
        s0, x0, y0, th0, k_prev = self._end()
        n = max(int(math.ceil(length / KNOT_SPACING - 1e-9)), 1)
        u = np.linspace(0.0, length, n + 1)
        a = (k1 - k0) / (2.0 * length)

        def heading(v: FloatArray) -> FloatArray:
            return th0 + k0 * v + a * v * v

        h = np.diff(u)
        nodes = u[:-1, None] + 0.5 * h[:, None] * (_GL_NODES[None, :] + 1.0)
        th_nodes = heading(nodes)
        dx = 0.5 * h * (np.cos(th_nodes) @ _GL_WEIGHTS)
        dy = 0.5 * h * (np.sin(th_nodes) @ _GL_WEIGHTS)
        start = 0 if k0 != k_prev else 1  # keep the duplicate knot only at a curvature jump
        xs = x0 + np.concatenate(([0.0], np.cumsum(dx)))
        ys = y0 + np.concatenate(([0.0], np.cumsum(dy)))
        self.s.append((s0 + u)[start:])
        self.x.append(xs[start:])
        self.y.append(ys[start:])
        self.th.append(heading(u)[start:])
        self.k.append((k0 + (k1 - k0) * u / length)[start:])

    def line(self, length: float) -> None:
        self.piece(length, 0.0, 0.0)

    def arc(self, length: float, curvature: float) -> None:
        self.piece(length, curvature, curvature)

    def s_curve(self, x_length: float, shift: float) -> float:
        """Four-clothoid lane change: exactly ``shift`` over exactly ``x_length``; returns kappa_m.

        Curvature triangle +kappa_m / -kappa_m over arc length S (docs/equations.md 1.10). The
        heading peaks at theta_m = kappa_m*S/4 at mid-curve, and each half is symmetric about
        theta_m/2, so the chord of the S-curve has direction theta_m/2 exactly:
        theta_m = 2*atan(shift/x_length). S then follows from the x extent of the unit-length
        shape (Fresnel integrals, quadrature). The small-angle formula kappa_m = 8A/L^2 of 1.10
        is the first-order term; exact kappa_m is slightly smaller (-0.43 % at A = 5 m, L = 80 m).
        Must start on a straight (heading 0 along +x).
        """
        theta_m = 2.0 * math.atan2(shift, x_length)
        x_unit = _s_curve_unit_x(abs(theta_m))
        arc_length = x_length / x_unit
        kappa_m = 4.0 * theta_m / arc_length
        quarter = arc_length / 4.0
        for k0, k1 in ((0.0, kappa_m), (kappa_m, 0.0), (0.0, -kappa_m), (-kappa_m, 0.0)):
            self.piece(quarter, k0, k1)
        return kappa_m

    def build(self, path_type: str, params: Any, lanes: tuple[Lane, ...],
              lane_width: float) -> Path:
        cat = np.concatenate
        return Path(cat(self.s), cat(self.x), cat(self.y), cat(self.th), cat(self.k),
                    path_type=path_type, params=params, lanes=lanes, lane_width=lane_width)


def _s_curve_unit_x(theta_m: float) -> float:
    """x extent of the four-clothoid S-curve of unit arc length and peak heading theta_m."""
    nodes, weights = np.polynomial.legendre.leggauss(64)
    u = 0.125 * (nodes + 1.0)  # one quarter (a single clothoid) of the unit S-curve
    kappa_m = 4.0 * theta_m
    rising = kappa_m * 2.0 * u * u            # heading over the first quarter, 0 -> theta_m/2
    falling = theta_m - kappa_m * 2.0 * (0.25 - u) ** 2  # second quarter, theta_m/2 -> theta_m
    # The second half mirrors the first (same cos), so x = 2 * first half.
    return 2.0 * 0.125 * float(weights @ (np.cos(rising) + np.cos(falling)))


# --- parameter dataclasses ---------------------------------------------------------------------


def _num(default: float, unit: str, lo: float, hi: float, doc: str, lo_open: bool = False) -> Any:
    """Numeric parameter: allowed range [lo, hi] (or (lo, hi] with lo_open) in metadata."""
    return field(default=default,
                 metadata={"unit": unit, "range": (lo, hi), "lo_open": lo_open, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    return field(default=default, metadata={"choices": choices, "doc": doc})


_DIRECTIONS: Final = ("left", "right")


@dataclass(frozen=True)
class StraightParams:
    """``straight``: a line along +x."""

    length_m: float = _num(300.0, "m", 0.0, 1.0e4, "length", lo_open=True)


@dataclass(frozen=True)
class ClothoidLaneChangeParams:
    """``clothoid_lane_change``: seed 000 case 1 (docs/equations.md 1.10, 4.1 item 13).

    Straight lead-in to x = start_x_m, a four-clothoid S-curve shifting the path by exactly
    shift_m (> 0 to the left; seed 000: one 5 m lane) over exactly change_length_m of x
    (proposed default 80 m; the paper's literal 20 m needs ay = 40 m/s^2 at 20 m/s and is not
    drivable), then after_m of straight. |shift_m| <= change_length_m keeps the curve a graph
    y(x) (peak heading <= 90 deg).
    """

    start_x_m: float = _num(90.0, "m", 0.0, 1.0e4, "x where the lane change starts")
    change_length_m: float = _num(80.0, "m", 5.0, 1.0e3, "x length of the lane change (L_lc)")
    shift_m: float = _num(5.0, "m", -20.0, 20.0, "lateral shift A (> 0 left)")
    after_m: float = _num(250.0, "m", 0.0, 1.0e4, "straight length after the lane change")


@dataclass(frozen=True)
class CircleThenLineParams:
    """``circle_then_line``: seed 000 case 2, quarter circle R = 100 m right + line (1.10)."""

    radius_m: float = _num(100.0, "m", 5.0, 1.0e4, "arc radius R")
    direction: str = _choice("right", _DIRECTIONS, "turn direction (right: rho = -1/R)")
    arc_angle_deg: float = _num(90.0, "deg", 0.0, 360.0, "arc angle", lo_open=True)
    line_m: float = _num(200.0, "m", 0.0, 1.0e4, "tangent line length after the arc")
    lead_in_m: float = _num(0.0, "m", 0.0, 1.0e4, "straight before the arc")


@dataclass(frozen=True)
class SmoothDoubleLaneChangeParams:
    """``smooth_double_lane_change``: Falcone et al. 2007 tanh DLC (docs/equations.md 2.8).

    Y(X) = (4.05/2)(1 + tanh z1) - (5.7/2)(1 + tanh z2), z1 = (2.4/25)(X - 27.19) - 1.2,
    z2 = (2.4/21.95)(X - 56.46) - 1.2, for X in [0, x_end_m]; ends at Y = -1.65 m.
    """

    x_end_m: float = _num(250.0, "m", 100.0, 1.0e4,
                          "last X of the path (manoeuvre done by ~100 m)")


_ISO_LINES: Final = ("drivable", "lane_centres")
#: [m] the drivable line keeps the body this far inside the binding cone lines, so that rounding
#: in the knot integration (~1e-12 m) cannot put a car on the line outside a cone lane
_ISO_INSET_M: Final[float] = 1e-6


@dataclass(frozen=True)
class Iso3888Params:
    """``iso3888_double_lane_change``: ISO 3888-1:2018 double lane-change track and its line.

    Sections (x lengths): 1 = 15 m entry lane, width w1 = 1.1*w + 0.25 m; 2 = 30 m transition;
    3 = 25 m side lane, width w3 = 1.2*w + 0.25 m, offset lane_offset_m; 4 = 25 m transition;
    5 and 6 = 15 m + 15 m exit lane, width w5 = 1.3*w + 0.25 m (w = vehicle width; 125 m in
    all). Lane placement (our reading of the standard's figure): the lane offset is measured
    between the right-hand cone lines of sections 1 and 3, and the exit lane shares its
    right-hand line with the entry lane. For a left track, lane centres are y1 = 0,
    y3 = -w1/2 + lane_offset_m + w3/2, y5 = -w1/2 + w5/2 (mirrored for direction = right).
    ``Path.lanes`` holds the four cone lanes (:func:`cone_lanes`); ``Path.lane_width`` is the
    entry-lane width.

    ``line = drivable`` (default; docs/equations.md 2.8, ISO 3888-1 paragraph): the gentlest
    line, lowest peak |curvature|, among those straight along x in every cone lane, so that a
    body of width w centred on the line stays inside the cones whatever its length (the body
    is aligned with the lane). In a lane of width W the line may lie anywhere within
    +-(W - w)/2 of the lane centre: it runs on y = 0 in section 1 (where every path starts),
    on the band edge of section 3 nearest the entry lane, y_a = lane_offset_m - 0.05*w - 0.125
    (3.290 m), and on the band edge of sections 5-6 nearest section 3, y_c = min(y_a,
    0.25*w + 0.125) (0.550 m), so the transitions shift by 3.290 m over 30 m and 2.740 m over
    25 m instead of the lane centres' 3.585 m and 3.415 m (values for w = 1.7 m, left, offset
    3.5 m). Over a transition of x length L and shift h with heading 0 at both ends, no line
    has a peak curvature below the two-arc S-curve's 2*sin(2*atan(h/L))/L (the curvature
    bang-bang +-K; small-angle 4*h/L^2): 0.017328 1/m in section 4, 8.56 m/s^2 at 80 km/h.
    The line cannot reach that bound with a continuous curvature; it uses the curvature
    trapezoid, :func:`_iso3888_s_curve`: four clothoid ramps (together ``ramp_fraction`` of
    the S-curve's arc length) around two arcs of +-K. The default 0.25 gives ramps of 1.58 m
    in section 4, whose kinematic front-steer rate L*v*dK/ds at 80 km/h (0.49 rad/s for
    L = 1.77 m) is half the front servo's rate limit (1 rad/s, vehicle_chen2019.yaml), at a
    peak curvature 14 % over the bound: 0.019794 1/m (section 4; 0.016505 1/m in section 2),
    i.e. v^2 * 0.019794 = 5.50, 7.48, 9.77 m/s^2 at 60, 70, 80 km/h, 0.7*g on mu = 1 at
    18.6 m/s (67 km/h). ``ramp_fraction = 1`` is the four-clothoid curvature triangle
    (:meth:`_Builder.s_curve`). Curvature continuous and piecewise linear (G2), heading
    and curvature 0 over every cone lane. The body check with heading ignored (the body's y
    extent taken as +-w/2) is what the run metrics apply (ftc_tools.metrics).

    ``line = lane_centres``: the earlier reference, straight on each lane centre in sections
    1, 3, 5, 6 and a four-clothoid S-curve (:meth:`_Builder.s_curve`) across exactly sections 2
    and 4; peak curvature 0.0428 1/m (21 m/s^2 at 80 km/h: not drivable at the ISO speed).
    ``ramp_fraction`` does not apply to it.
    """

    vehicle_width_m: float = _num(1.7, "m", 1.0, 3.0, "vehicle width w (docs/equations.md 2.2: 1.7 m)")
    lane_offset_m: float = _num(3.5, "m", 0.5, 10.0, "ISO lane offset (section 3)")
    direction: str = _choice("left", _DIRECTIONS, "side of the section-3 lane")
    lead_in_m: float = _num(0.0, "m", 0.0, 1.0e4, "straight before section 1")
    lead_out_m: float = _num(0.0, "m", 0.0, 1.0e4, "straight after section 6")
    line: str = _choice("drivable", _ISO_LINES,
                        "drivable: gentlest line aligned in the cone lanes; lane_centres: the "
                        "lane centres joined by four-clothoid S-curves")
    ramp_fraction: float = _num(0.25, "-", 0.0, 1.0,
                                "drivable line: share of each S-curve's arc length in its four "
                                "curvature ramps (1: curvature triangle)", lo_open=True)


@dataclass(frozen=True)
class Iso3888_2Params:
    """``iso3888_2_obstacle_avoidance``: ISO 3888-2:2011 obstacle-avoidance track and its line.

    Sections (x lengths, 61 m in all): 1 = 12 m entry lane, width w1 = 1.1*w + 0.25 m;
    2 = 13.5 m transition; 3 = 11 m side lane, width w3 = w + 1 m; 4 = 12.5 m transition;
    5 = 12 m exit lane, width w5 = 1.3*w + 0.25 m but at least 3 m (w = vehicle width).
    Lane placement (our reading of the standard's figure, as for ISO 3888-1): the lane offset
    of 1 m lies between the left-hand cone line of section 1 and the right-hand one of
    section 3, and the exit lane shares its right-hand line with the entry lane. For a left
    track, lane centres y1 = 0, y3 = w1/2 + 1 + w3/2, y5 = -w1/2 + w5/2 (mirrored for right).

    The line is built as :class:`Iso3888Params`' drivable line (docs/equations.md 2.8, ISO 3888-2
    paragraph): straight along x in every cone lane, on y = 0 in section 1, on the band edge of
    section 3 nearest the entry lane, y_a = w1/2 + 1 + w/2 (2.910 m for w = 1.7 m), and on the
    band edge of section 5 nearest section 3, y_c = min(y_a, w5 - 1.05*w - 0.125) (1.090 m),
    joined across sections 2 and 4 by curvature-trapezoid S-curves (:func:`_iso3888_s_curve`).
    The obstacle-avoidance track is far shorter than ISO 3888-1's: the 2.910 m shift over
    13.5 m needs a peak curvature of at least 0.0610 1/m (the two-arc bound); with the default
    ``ramp_fraction`` 0.8 it is 0.10128 1/m, whose ramps keep the kinematic front-steer rate
    L*v*dK/ds at about half the front servo's 1 rad/s (0.53 rad/s for L = 1.77 m) at the speed
    where the line needs 0.7 g on mu = 1 (8.2 m/s; ramp_fraction 0.25, ISO 3888-1's, would ask
    1.4 rad/s there); i.e. v^2 * 0.10128 = 10.1, 22.8 m/s^2 at 10, 15 m/s. A line aligned with
    every cone lane is the conservative reading: drivers of this test yaw the body inside the
    short side lane, which this line does not exploit. ``Path.lanes`` holds the three cone
    lanes; ``Path.lane_width`` is the entry-lane width.
    """

    vehicle_width_m: float = _num(1.7, "m", 1.0, 3.0, "vehicle width w (docs/equations.md 2.2: 1.7 m)")
    direction: str = _choice("left", _DIRECTIONS, "side of the section-3 lane")
    lead_in_m: float = _num(0.0, "m", 0.0, 1.0e4, "straight before section 1")
    lead_out_m: float = _num(0.0, "m", 0.0, 1.0e4, "straight after section 5")
    ramp_fraction: float = _num(0.8, "-", 0.0, 1.0,
                                "share of each S-curve's arc length in its four curvature ramps "
                                "(1: curvature triangle)", lo_open=True)


@dataclass(frozen=True)
class CircleParams:
    """``circle``: constant radius (steady-state circle), starting at the origin heading +x."""

    radius_m: float = _num(50.0, "m", 5.0, 1.0e4, "radius R")
    direction: str = _choice("left", _DIRECTIONS, "turn direction (left: rho = +1/R)")
    turns: float = _num(1.0, "-", 0.0, 100.0, "number of full turns", lo_open=True)


# --- path constructors -------------------------------------------------------------------------


def _sign(direction: str) -> float:
    return 1.0 if direction == "left" else -1.0


def _straight(p: StraightParams, w: float) -> Path:
    b = _Builder()
    b.line(p.length_m)
    return b.build("straight", p, (Lane("lane", 0.0, p.length_m, 0.0, w),), w)


def _clothoid_lane_change(p: ClothoidLaneChangeParams, w: float) -> Path:
    if abs(p.shift_m) > p.change_length_m:
        raise PathParamError("clothoid_lane_change", "shift_m",
                             f"|{p.shift_m}| m exceeds change_length_m = {p.change_length_m} m; "
                             f"allowed: 0 < |shift_m| <= change_length_m")
    if p.shift_m == 0.0:
        raise PathParamError("clothoid_lane_change", "shift_m",
                             "must be non-zero; allowed: [-20, 20] m except 0")
    b = _Builder()
    b.line(p.start_x_m)
    b.s_curve(p.change_length_m, p.shift_m)
    b.line(p.after_m)
    x_end = p.start_x_m + p.change_length_m + p.after_m
    lanes = (Lane("initial", 0.0, x_end, 0.0, w), Lane("target", 0.0, x_end, p.shift_m, w))
    return b.build("clothoid_lane_change", p, lanes, w)


def _circle_then_line(p: CircleThenLineParams, w: float) -> Path:
    b = _Builder()
    b.line(p.lead_in_m)
    b.arc(p.radius_m * math.radians(p.arc_angle_deg), _sign(p.direction) / p.radius_m)
    b.line(p.line_m)
    return b.build("circle_then_line", p, (), w)


def _circle(p: CircleParams, w: float) -> Path:
    b = _Builder()
    b.arc(2.0 * math.pi * p.radius_m * p.turns, _sign(p.direction) / p.radius_m)
    return b.build("circle", p, (), w)


def _iso3888_s_curve(b: _Builder, x_length: float, shift: float, ramp_fraction: float) -> float:
    """Trapezoid-curvature S-curve: exactly ``shift`` over exactly ``x_length``; returns K.

    Curvature over arc length S: ramp 0 -> K, arc K, ramp K -> 0, then the same with -K; each
    ramp (clothoid) is r = ramp_fraction*S/4 long, each arc S*(1 - ramp_fraction)/2. As in
    :meth:`_Builder.s_curve` each half is symmetric about its midpoint, so the chord has the
    direction theta_m/2 of half the peak heading: theta_m = 2*atan(shift/x_length), and
    K = theta_m/(S/2 - r) (the area of one trapezoid). S follows from the x extent of the
    unit-length shape (quadrature). ramp_fraction -> 0 tends to the two-arc bound
    2*sin(theta_m)/x_length; ramp_fraction = 1 is the four-clothoid triangle. A zero shift
    is a straight line (returns 0). Must start on a straight heading along +x.
    """
    if shift == 0.0:
        b.line(x_length)
        return 0.0
    theta_m = 2.0 * math.atan2(shift, x_length)
    ramp_u = 0.25 * ramp_fraction            # ramp length of the unit-length S-curve
    k_u = theta_m / (0.5 - ramp_u)           # its peak curvature
    nodes, weights = np.polynomial.legendre.leggauss(64)

    def integral(u0: float, u1: float, heading: Callable[[FloatArray], FloatArray]) -> float:
        u = u0 + 0.5 * (u1 - u0) * (nodes + 1.0)
        return 0.5 * (u1 - u0) * float(weights @ np.cos(heading(u)))

    half_rate = 0.5 * k_u / ramp_u           # heading = half_rate * u^2 on the first ramp
    x_half = (integral(0.0, ramp_u, lambda u: half_rate * u * u)
              + integral(ramp_u, 0.5 - ramp_u,
                         lambda u: half_rate * ramp_u ** 2 + k_u * (u - ramp_u))
              + integral(0.5 - ramp_u, 0.5, lambda u: theta_m - half_rate * (0.5 - u) ** 2))
    arc_length = x_length / (2.0 * x_half)   # the second half mirrors the first (same cos)
    kappa = k_u / arc_length
    ramp, hold = ramp_u * arc_length, (0.5 - 2.0 * ramp_u) * arc_length
    for k0, k1, length in ((0.0, kappa, ramp), (kappa, kappa, hold), (kappa, 0.0, ramp),
                           (0.0, -kappa, ramp), (-kappa, -kappa, hold), (-kappa, 0.0, ramp)):
        b.piece(length, k0, k1)
    return kappa


def _iso3888_drivable_levels(p: Iso3888Params) -> tuple[float, float]:
    """y of the drivable line in section 3 and in sections 5-6 (Iso3888Params docstring)."""
    sign, w = _sign(p.direction), p.vehicle_width_m
    # band of the line in section 3 = [offset - 0.05 w - 0.125, offset + 0.15 w + 0.125] and in
    # sections 5-6 = [-0.05 w - 0.125, 0.25 w + 0.125] (left track; lane y +- (W - w)/2)
    y_a = p.lane_offset_m - 0.05 * w - 0.125 + _ISO_INSET_M
    y_c = min(y_a, 0.25 * w + 0.125 - _ISO_INSET_M)
    return sign * y_a, sign * y_c


def _iso3888(p: Iso3888Params, w: float) -> Path:
    del w  # the ISO lane widths follow from the vehicle width
    sign = _sign(p.direction)
    w1, w3, w5 = (f * p.vehicle_width_m + 0.25 for f in (1.1, 1.2, 1.3))
    y3 = sign * (-w1 / 2.0 + p.lane_offset_m + w3 / 2.0)
    y5 = sign * (-w1 / 2.0 + w5 / 2.0)
    x1 = p.lead_in_m
    b = _Builder()
    b.line(p.lead_in_m + 15.0)
    if p.line == "lane_centres":
        b.s_curve(30.0, y3)
        b.line(25.0)
        b.s_curve(25.0, y5 - y3)
    else:
        y_a, y_c = _iso3888_drivable_levels(p)
        _iso3888_s_curve(b, 30.0, y_a, p.ramp_fraction)
        b.line(25.0)
        _iso3888_s_curve(b, 25.0, y_c - y_a, p.ramp_fraction)
    b.line(30.0 + p.lead_out_m)
    lanes = (Lane("section_1", x1, x1 + 15.0, 0.0, w1),
             Lane("section_3", x1 + 45.0, x1 + 70.0, y3, w3),
             Lane("section_5", x1 + 95.0, x1 + 110.0, y5, w5),
             Lane("section_6", x1 + 110.0, x1 + 125.0, y5, w5))
    return b.build("iso3888_double_lane_change", p, lanes, w1)


def _iso3888_2(p: Iso3888_2Params, w: float) -> Path:
    del w  # the ISO lane widths follow from the vehicle width
    sign, wv = _sign(p.direction), p.vehicle_width_m
    w1, w3, w5 = 1.1 * wv + 0.25, wv + 1.0, max(1.3 * wv + 0.25, 3.0)
    y3 = w1 / 2.0 + 1.0 + w3 / 2.0
    y5 = -w1 / 2.0 + w5 / 2.0
    # band edges (Iso3888_2Params docstring), kept _ISO_INSET_M inside the binding cone lines
    y_a = w1 / 2.0 + 1.0 + wv / 2.0 + _ISO_INSET_M
    y_c = min(y_a, -w1 / 2.0 + w5 - wv / 2.0 - _ISO_INSET_M)
    x1 = p.lead_in_m
    b = _Builder()
    b.line(p.lead_in_m + 12.0)
    _iso3888_s_curve(b, 13.5, sign * y_a, p.ramp_fraction)
    b.line(11.0)
    _iso3888_s_curve(b, 12.5, sign * (y_c - y_a), p.ramp_fraction)
    b.line(12.0 + p.lead_out_m)
    lanes = (Lane("section_1", x1, x1 + 12.0, 0.0, w1),
             Lane("section_3", x1 + 25.5, x1 + 36.5, sign * y3, w3),
             Lane("section_5", x1 + 49.0, x1 + 61.0, sign * y5, w5))
    return b.build("iso3888_2_obstacle_avoidance", p, lanes, w1)


#: Path types whose :attr:`Path.lanes` are cone lanes the vehicle body must stay inside (the
#: ISO 3888-1 and -2 gates), not road lanes that a lane change crosses.
CONE_LANE_PATH_TYPES: Final = frozenset({"iso3888_double_lane_change", "iso3888_2_obstacle_avoidance"})


def cone_lanes(path: Path) -> tuple[Lane, ...]:
    """The cone lanes of ``path`` (:data:`CONE_LANE_PATH_TYPES`), empty for other paths."""
    return path.lanes if path.path_type in CONE_LANE_PATH_TYPES else ()


# docs/equations.md 2.8 (Falcone et al. 2007) constants: Y = (DY1/2)(1 + tanh z1) - (DY2/2)(1 + tanh z2)
_DLC_DY1, _DLC_DY2 = 4.05, 5.7         # [m]
_DLC_C1, _DLC_C2 = 2.4 / 25.0, 2.4 / 21.95  # [1/m] dz/dX
_DLC_X1, _DLC_X2 = 27.19, 56.46        # [m]


def dlc_reference(x: Any) -> tuple[Any, Any, Any]:
    """Falcone tanh double lane change of docs/equations.md 2.8: (Y, dY/dX, d2Y/dX2) at X [m].

    psi_ref(X) = arctan(dY/dX) (2.8). Works on floats and numpy arrays.
    """
    z1 = _DLC_C1 * (np.asarray(x) - _DLC_X1) - 1.2
    z2 = _DLC_C2 * (np.asarray(x) - _DLC_X2) - 1.2
    t1, t2 = np.tanh(z1), np.tanh(z2)
    sech1, sech2 = 1.0 - t1 * t1, 1.0 - t2 * t2  # sech^2
    y = 0.5 * _DLC_DY1 * (1.0 + t1) - 0.5 * _DLC_DY2 * (1.0 + t2)
    dy = 0.5 * _DLC_DY1 * _DLC_C1 * sech1 - 0.5 * _DLC_DY2 * _DLC_C2 * sech2
    ddy = -_DLC_DY1 * _DLC_C1 ** 2 * sech1 * t1 + _DLC_DY2 * _DLC_C2 ** 2 * sech2 * t2
    return y, dy, ddy


def _smooth_double_lane_change(p: SmoothDoubleLaneChangeParams, w: float) -> Path:
    n = max(int(math.ceil(p.x_end_m / KNOT_SPACING)), 1)
    xs = np.linspace(0.0, p.x_end_m, n + 1)
    h = np.diff(xs)
    nodes = xs[:-1, None] + 0.5 * h[:, None] * (_GL_NODES[None, :] + 1.0)
    ds = 0.5 * h * (np.sqrt(1.0 + dlc_reference(nodes)[1] ** 2) @ _GL_WEIGHTS)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    y, dy, ddy = dlc_reference(xs)
    heading = np.arctan(dy)
    curvature = ddy / (1.0 + dy * dy) ** 1.5
    return Path(s, xs, y, heading, curvature, path_type="smooth_double_lane_change", params=p,
                lanes=(), lane_width=w)


_PathMaker = Callable[[Any, float], Path]

#: path type -> (parameter dataclass, constructor)
PATH_TYPES: Final[dict[str, tuple[type, _PathMaker]]] = {
    "straight": (StraightParams, _straight),
    "clothoid_lane_change": (ClothoidLaneChangeParams, _clothoid_lane_change),
    "circle_then_line": (CircleThenLineParams, _circle_then_line),
    "smooth_double_lane_change": (SmoothDoubleLaneChangeParams, _smooth_double_lane_change),
    "iso3888_double_lane_change": (Iso3888Params, _iso3888),
    "iso3888_2_obstacle_avoidance": (Iso3888_2Params, _iso3888_2),
    "circle": (CircleParams, _circle),
}


def describe_param(params_type: type, name: str) -> str:
    """Allowed values of one parameter, e.g. ``'(0, 10000] m'`` or ``'left, right'``."""
    meta = {f.name: f.metadata for f in fields(params_type)}[name]
    if "choices" in meta:
        return ", ".join(meta["choices"])
    lo, hi = meta["range"]
    return f"{'(' if meta['lo_open'] else '['}{lo:g}, {hi:g}] {meta['unit']}"


def _checked_value(path_type: str, params_type: type, f: Any, value: Any) -> Any:
    """Value of parameter field ``f`` after type and range checks (raises PathParamError)."""
    allowed = describe_param(params_type, f.name)
    if "choices" in f.metadata:
        if value not in f.metadata["choices"]:
            raise PathParamError(path_type, f.name,
                                 f"{value!r} is not allowed; allowed: {allowed}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PathParamError(path_type, f.name,
                             f"{value!r} is not a number; allowed: {allowed}")
    lo, hi = f.metadata["range"]
    value = float(value)
    low_ok = value > lo if f.metadata["lo_open"] else value >= lo
    if not (math.isfinite(value) and low_ok and value <= hi):
        raise PathParamError(path_type, f.name, f"{value:g} is out of range; allowed: {allowed}")
    return value


def make_path(path_type: str, params: Mapping[str, Any] | None = None, *,
              lane_width_m: float = DEFAULT_LANE_WIDTH) -> Path:
    """Build a path of ``path_type`` from a parameter mapping (missing keys take defaults).

    Unknown types, unknown parameters, wrong types and out-of-range values raise
    :class:`PathParamError` (a ValueError) naming the type, the field and the allowed values.
    ``lane_width_m`` is the nominal lane width of the road (docs/equations.md 2.2; seed 000 case 1:
    5 m); the ISO track derives its lane widths from ``vehicle_width_m`` instead.
    """
    if path_type not in PATH_TYPES:
        raise PathParamError(str(path_type), "type",
                             f"unknown path type; allowed: {', '.join(PATH_TYPES)}")
    params_type, maker = PATH_TYPES[path_type]
    by_name = {f.name: f for f in fields(params_type)}
    if params is not None and not isinstance(params, Mapping):
        raise PathParamError(path_type, "params",
                             f"expected a mapping of parameters, got {type(params).__name__}; "
                             f"allowed keys: {', '.join(by_name)}")
    values = {}
    for key, value in dict(params or {}).items():
        if key not in by_name:
            raise PathParamError(path_type, str(key),
                                 f"unknown parameter; allowed: {', '.join(by_name)}")
        values[key] = _checked_value(path_type, params_type, by_name[key], value)
    if isinstance(lane_width_m, bool) or not (isinstance(lane_width_m, (int, float))
                                              and 0.5 <= lane_width_m <= 20.0):
        raise PathParamError(path_type, "lane_width_m",
                             f"{lane_width_m!r} is out of range; allowed: [0.5, 20] m")
    return maker(params_type(**values), float(lane_width_m))


def warm_kernels() -> None:
    """Compile (or load from numba's disk cache) the projection kernels on a three-knot path:
    a node reading a path calls it while it starts (ftc_common.stage_node), before the path
    arrives, so its first projection does not stall in the compiler."""
    s = np.array([0.0, 5.0, 10.0])
    path = Path(s, s.copy(), np.zeros(3), np.zeros(3), np.zeros(3))
    path.project(1.0, 0.5, 0.0)
    path.project(2.0, 0.5, 0.0, s_hint=1.0)
    path.pose_at(3.0)
    path.curvature_at(3.0)
