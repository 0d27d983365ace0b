"""
Discrete Luenberger observer on the seed-000 design model: the baseline of the SMO.

Seed 002 eqs 5-6 (docs/equations.md 3.2) applied to eq 11 without fault and switching terms
(docs/equations.md 3.2 [proposed]): the affine model x_dot = A(vx)*x + B*u + E*rho
(:mod:`ftc_common.design_model`, E = [0, 0, -vx, 0]') is discretised exactly with a
zero-order hold of u and rho over the period dt (the plant holds u over the period too)::

    [Ad, Bd, Ed] from expm([[A, B, E], [0, 0, 0]]*dt),  recomputed every step at the measured vx

and the gain places the error poles at z = exp(p*dt) for the continuous poles p of
docs/equations.md 1.5 ({-10, -12, -14, -16} rad/s), gain-scheduled on vx (one gain per speed bin,
designed at the bin centre, cached). Two forms, same interface as the SMO:

* ``'current'`` (default): predict with u_{k-1}, then correct with y_k (current estimator,
  Franklin-Powell-Workman, Digital Control of Dynamic Systems, sec. 8.2)::

      x_pred = Ad*x_hat_{k-1} + Bd*u_{k-1} + Ed*rho_{k-1}
      x_hat_k = x_pred + M*(y_k - C*x_pred),  eig(Ad - M*C*Ad) = exp(p*dt)

* ``'predictor'``: eq 5 as printed, x_hat_k = Ad*x_hat_{k-1} + Bd*u_{k-1} + Ed*rho_{k-1}
  + Ld*(y_{k-1} - C*x_hat_{k-1}), eig(Ad - Ld*C) = exp(p*dt) (eq 6 with |z| < 1, the [fix] of
  docs/equations.md 3.2); the estimate published at t_k has not used y_k (one period older data).

Time index as for the SMO: ``step()`` at sample k takes y_k, vx_k, rho_k and u_{k-1} and
returns the estimate at t_k; the first call only initialises (x0, or [0, y_0]). The
curvature held over [t_{k-1}, t_k] is rho_{k-1} (ZOH, the value known at the start).

Rear steering (docs/equations.md 4.3 item 1, 4WS plant): ``step(..., rear_steer=d_r_k)`` adds the
measured rear road-wheel angle as a known input, x_dot = A*x + B*u + E*rho + B_rear*d_r
(:func:`ftc_common.design_model.B_rear`), discretised like the other inputs
(:func:`rear_input_column`, ZOH). d_r_k is measured at t_k, the END of [t_{k-1}, t_k]; the
prediction holds the interval mean of the line between the two samples,
(d_r_{k-1} + d_r_k)/2 (the SMO's 'foh' and the TDE use the same mean; the end value alone
would be at most 5 mrad off at 10 ms and the 0.5 rad/s rear rate limit). The default 0.0
leaves every result bit for bit as without the argument.

Pure numpy/scipy, no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from ftc_common.design_model import A, B_rear, C, coefficients, DesignParams, V_MIN
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.linalg
import scipy.signal

from ftc_observer.smo import ObserverOutput

FloatArray = NDArray[np.float64]

LUENBERGER_FORMS = ('current', 'predictor')


@dataclass(frozen=True)
class LuenbergerParams:
    """Poles, scheduling and form of the discrete Luenberger observer (docs/equations.md 3.2)."""

    poles: tuple[float, float, float, float] = (-10.0, -12.0, -14.0, -16.0)  # [rad/s] continuous
    speed_bin: float = 0.5          # [m/s] gain-scheduling bin width
    v_min: float = V_MIN            # [m/s] model evaluated at max(vx, v_min)
    form: str = 'current'           # | 'predictor' (seed 002 eq 5 as printed)

    def __post_init__(self) -> None:
        if len(self.poles) != 4 or len(set(self.poles)) != 4 \
                or not all(math.isfinite(p) and p < 0.0 for p in self.poles):
            raise ValueError(f'poles must be 4 distinct finite negative numbers, '
                             f'got {self.poles!r}')
        for name in ('speed_bin', 'v_min'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if self.form not in LUENBERGER_FORMS:
            raise ValueError(f'form {self.form!r} is not allowed; allowed: '
                             f'{", ".join(LUENBERGER_FORMS)}')


def discretise(design: DesignParams, vx: float, dt: float,
               v_min: float = V_MIN) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    ZOH discretisation (Ad 4x4, Bd 4x2, Ed 4) of eq 11's x_dot = A*x + B*u + E*rho at vx.

    One matrix exponential of the augmented system [[A, B, E], [0, 0, 0]]*dt (exact for u
    and rho constant over dt).
    """
    c = coefficients(design, vx, v_min)
    # [[A, B, E], [0, 0, 0]]*dt, entries as A(c), B(c), E(c) (design_model) times dt
    a1, a2, a3, a4, b1, b2, b3, v = (q * dt for q in (c.a1, c.a2, c.a3, c.a4, c.b1, c.b2, c.b3,
                                                      c.vx))
    m = np.array([[a1, a2, 0.0, 0.0, b1, 0.0, 0.0],
                  [a3, a4, 0.0, 0.0, b2, b3, 0.0],
                  [0.0, 1.0 * dt, 0.0, 0.0, 0.0, 0.0, -c.vx * dt],
                  [v, 0.0, v, 0.0, 0.0, 0.0, 0.0],
                  _ZERO_ROW, _ZERO_ROW, _ZERO_ROW])
    phi = scipy.linalg.expm(m)
    return phi[:4, :4], phi[:4, 4:6], phi[:4, 6]


_ZERO_ROW = (0.0,) * 7
_ZEROS3 = np.zeros(3)


def rear_input_column(design: DesignParams, vx: float, dt: float,
                      v_min: float = V_MIN) -> FloatArray:
    """
    ZOH image Brd (4,) of the rear-steer column B_rear (docs/equations.md 4.3 item 1) at vx.

    x[k+1] = Ad*x[k] + ... + Brd*d_r for d_r held over dt; from expm([[A, B_rear], [0, 0]]*dt)
    (kept apart from :func:`discretise` so that one's results do not change).
    """
    c = coefficients(design, vx, v_min)
    m = np.zeros((5, 5))
    m[:4, :4] = A(c)
    m[:4, 4] = B_rear(c)
    return scipy.linalg.expm(m * dt)[:4, 4]


def observer_gain(ad: FloatArray, dt: float, poles: tuple[float, ...],
                  form: str) -> FloatArray:
    """
    Gain (4x3) placing the discrete error poles at z = exp(p*dt) (docs/equations.md 3.2).

    'current': M with eig(Ad - M*C*Ad) = z (pole placement on (Ad', (C*Ad)')); 'predictor':
    Ld with eig(Ad - Ld*C) = z (eq 6).
    """
    z = np.exp(np.asarray(poles, dtype=float) * dt)
    out = C @ ad if form == 'current' else C
    return scipy.signal.place_poles(ad.T, out.T, z).gain_matrix.T


class LuenbergerObserver:
    """Discrete Luenberger observer behind the SMO interface (module docstring)."""

    def __init__(self, design: DesignParams, params: LuenbergerParams = LuenbergerParams(),
                 period: float = 0.01, x0: Optional[ArrayLike] = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
        self.design = design
        self.params = params
        self.period = float(period)
        self._gains: dict[int, FloatArray] = {}
        self.invalid_inputs = 0
        self.reset(x0)

    def reset(self, x0: Optional[ArrayLike] = None) -> None:
        """Forget the history; the next step() initialises from x0 (or [0, y] if None)."""
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float).reshape(-1)
            if x0.shape != (4,):
                raise ValueError(f'x0 must have 4 entries, got shape {x0.shape}')
        self._x0 = None if x0 is None else x0.copy()
        self._x: Optional[FloatArray] = None
        self._y_prev = np.zeros(3)
        self._rho_prev = 0.0
        self._rear_prev = 0.0
        self._last: Optional[ObserverOutput] = None
        self.invalid_inputs = 0

    def gain(self, vx: float) -> FloatArray:
        """Observer gain (M or Ld, 4x3) used at speed vx (per speed bin, cached; a copy)."""
        return self._gain(vx).copy()

    def _gain(self, vx: float) -> FloatArray:
        """The cached gain itself (not to be modified)."""
        p = self.params
        index = round(max(vx, p.v_min) / p.speed_bin)
        gain = self._gains.get(index)
        if gain is None:
            ad, _, _ = discretise(self.design, max(index * p.speed_bin, p.v_min), self.period,
                                  p.v_min)
            # C order, as the copy gain() hands out (the BLAS kernel depends on the layout)
            gain = observer_gain(ad, self.period, p.poles, p.form).copy()
            self._gains[index] = gain
        return gain

    def step(self, y: ArrayLike, vx: float, rho: float, u_prev: ArrayLike, *,
             rear_steer: float = 0.0) -> ObserverOutput:
        """
        Advance the estimate from t_{k-1} to t_k (seed 002 eq 5 on eq 11, see module doc).

        :param y: measured [yaw rate, heading error, lateral offset] at t_k [rad/s, rad, m]
        :param vx: measured forward speed at t_k [m/s]
        :param rho: path curvature at the projection of t_k [1/m]
        :param u_prev: command [delta_f, DeltaMz] applied over [t_{k-1}, t_k] [rad, N m]
        :param rear_steer: measured rear road-wheel angle d_r at t_k [rad], ISO (left
            positive); known input, the interval mean (d_r_{k-1} + d_r_k)/2 is held
            (module docstring). 0 = eq 11.
        :return: the estimate at t_k (switching_gain is zeros)
        """
        y = np.asarray(y, dtype=float).reshape(-1)
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        rear = float(rear_steer)
        if y.shape != (3,) or u.shape != (2,):
            raise ValueError(f'y needs 3 and u_prev 2 entries, got {y.shape}, {u.shape}')
        if not (all(map(math.isfinite, y.tolist())) and all(map(math.isfinite, u.tolist()))
                and math.isfinite(vx) and math.isfinite(rho) and math.isfinite(rear)):
            self.invalid_inputs += 1
            if self._last is None:
                raise ValueError('the first observer sample must be finite')
            return self._last
        if self._x is None:
            x = self._x0.copy() if self._x0 is not None else np.concatenate(([0.0], y))
            injection = np.zeros(4)
        else:
            ad, bd, ed = discretise(self.design, vx, self.period, self.params.v_min)
            gain = self._gain(vx)
            x_pred = ad @ self._x + bd @ u + ed * self._rho_prev
            if rear != 0.0 or self._rear_prev != 0.0:
                brd = rear_input_column(self.design, vx, self.period, self.params.v_min)
                x_pred = x_pred + brd * (0.5 * (self._rear_prev + rear))
            if self.params.form == 'current':
                correction = gain @ (y - x_pred[1:])  # C*x = x[1:]
            else:
                correction = gain @ (self._y_prev - self._x[1:])
            x = x_pred + correction
            injection = correction / self.period
        self._x = x
        self._y_prev, self._rho_prev, self._rear_prev = y, float(rho), rear
        # one read-only block [x_hat, e_y, 0, injection], the fields are views of it
        block = _frozen(np.concatenate((x, x[1:] - y, _ZEROS3, injection)))
        out = ObserverOutput(x_hat=block[:4], output_error=block[4:7],
                             switching_gain=block[7:10], injection=block[10:])
        self._last = out
        return out


def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


__all__ = ['LUENBERGER_FORMS', 'LuenbergerObserver', 'LuenbergerParams', 'discretise',
           'observer_gain', 'rear_input_column']
