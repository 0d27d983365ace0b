"""
Sliding-mode observer with boundary layer and adaptive switching gain, seed 000 eqs 12-15.

Estimates x = [beta, gamma, psi, e] of the design model (eq 11, :mod:`ftc_common.design_model`)
from the measured y = [yaw rate, heading error, lateral offset], the measured speed vx, the
path curvature rho and the COMMANDED input u = [delta_f, DeltaMz] (docs/equations.md 1.5)::

    x_hat_dot = f(x_hat, t) + B*u + H*(y - y_hat) + Gamma*lambda_y,  y_hat = C*x_hat   (12)
    lambda_y,i = -mu_i * sat(e_y,i / xi1_i),  e_y = y_hat - y            (13, componentwise)
    mu_i <- clamp(mu_i + K_i*|e_y,i|*sgn(|e_y,i| - xi0_i), mu_min_i, mu_max_i)      (15')

Options (docs/equations.md 1.5; the defaults are the [fix]/[proposed] forms, the alternatives the
paper-literal forms where one exists, so both can be compared):

* ``switching``: ``'componentwise'`` (Issue C fix, default) or ``'vector_norm'`` (eq 13 as
  printed: lambda_y = -mu .* e_y / max(||e_y||, xi1_norm));
* ``injection_map``: ``'steering_matched'`` (default here, see SmoParams for the measured
  reason; Gamma = [b1/b2 0 0; 1 0 0; 0 1 0; 0 0 1], also injects on beta for faults that act
  through the steering column or the front axle, g ~ [b1 b2 0 0]') or ``'output'`` (Issue A
  fix, Gamma = C', docs/equations.md's default);
* ``mu_law``: ``'plestan'`` (eq 15', default) or ``'product_crossing'`` (eq 15 with the lost
  operator read as '-': sgn((|e_k| - xi0)*(|e_k-1| - xi0)));
* ``measurement_hold``: ``'foh'`` (default) or ``'zoh'``, see "Time index" below.

H (output injection) is placed by pole placement on the linearisation A(vx) = df/dx,
eig(A - H*C) = {-10, -12, -14, -16} rad/s (docs/equations.md 1.5, [proposed]), gain-scheduled on
vx: one H per speed bin (width ``speed_bin``), designed at the bin centre and cached.

Substeps (the 10 ms period): eq 15's clamp mu_max = xi1/dt and the discrete boundary layer
(forward Euler of e_dot = -(mu/xi1)*e needs mu*dt/xi1 < 2) are stated for the integration
step dt. At dt = 10 ms the clamp would cap mu at [1, 0.5, 5], at or below docs/equations.md
1.11's mu0 = [1, 0.05, 0.2] on the yaw channel, so the switching term could no longer
dominate a case-1 fault (~1.4 rad/s^2). Each period is therefore integrated with n =
ceil(period / max_substep) forward-Euler substeps (10 x 1 ms by default), with u held (the
plant holds it too: ZOH) and mu updated every substep; K_i = Kbar_i*dt_sub and mu_max_i =
mu_max_scale * xi1_i/dt_sub are formed with the substep, so all 1.11 defaults (stated for
dt = 1 ms) apply unchanged.

Time index: ``step()`` at sample k receives y_k (measured at t_k), vx_k, rho_k and
u_{k-1} (the command applied by the plant over [t_{k-1}, t_k]) and integrates the observer
over that same interval, so the returned x_hat_k is the estimate AT t_k (the measurement's
stamp) and has used y_k. With ``'foh'`` (default) the measurement (and rho) seen by the
substeps is the straight line from y_{k-1} to y_k (causal: both samples are known when step
k runs), sampled at each substep's midpoint, i.e. the exact mean of that line over the
substep; this approximates the continuous-time observer (12) fed with the continuous output
(on the exact linear model: 0.002 deg sideslip error vs 0.03 deg with ``'zoh'``). With
``'zoh'`` y_k is held over the whole interval (the newest sample throughout, half a period
early on average). Either way y_k enters x_hat_k, also with a single substep. The first
call has no interval behind it: it only initialises and returns x0 (or [0, y_0] if x0 is
None); the estimation proper starts with the second call.

Rear steering (docs/equations.md 4.3 item 1, 4WS plant): ``step(..., rear_steer=d_r_k)`` adds
the measured rear road-wheel angle as a KNOWN input of the model, B_rear*d_r
(:func:`ftc_common.design_model.B_rear`), so the observer predicts the rear axle's effect
instead of leaving it to the switching term (and to the fault estimate, which would
otherwise report it as a fault). d_r_k is the angle MEASURED at t_k, i.e. at the end of
the interval [t_{k-1}, t_k] being integrated. It is a measurement like y, so it is held
like y: with ``'foh'`` the substeps see the line from d_r_{k-1} to d_r_k (its mean over the
interval is (d_r_{k-1} + d_r_k)/2, what the TDE's paper form subtracts, see
:mod:`ftc_observer.fault_estimator`), with ``'zoh'`` d_r_k throughout (the end-of-interval
value; at 10 ms and the 0.5 rad/s rear rate limit it is at most 5 mrad, ~0.2 rad/s^2 of
yaw acceleration, away from the interval mean). The default 0.0 (front-steer-only
vehicle) leaves every result bit for bit as without the argument.

The period step runs in the numba kernel :func:`ftc_observer.smo_kernel.smo_step` (state and
constants in float64 arrays owned by the observer); H is designed here (scipy) and cached per
speed bin. Pure numpy/scipy/numba, no ROS.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import copy
import math
from typing import Optional

from ftc_common.design_model import A, C, Coefficients, coefficients, DesignParams, V_MIN
import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.signal
from ftc_common.params import param
from ftc_observer import smo_kernel as K
from ftc_observer.smo_kernel import smo_step

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]

SWITCHING_MODES = ('componentwise', 'vector_norm')
INJECTION_MAPS = ('output', 'steering_matched')
MU_LAWS = ('plestan', 'product_crossing')
MEASUREMENT_HOLDS = ('foh', 'zoh')


def _positive(name: str, values: tuple[float, ...]) -> None:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) \
                or not (math.isfinite(v) and v > 0.0):
            raise ValueError(f'{name} must hold finite numbers > 0, got {values!r}')


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f'{name} = {value!r} is not allowed; allowed: {", ".join(allowed)}')


@dataclass(frozen=True)
class SmoParams:
    """
    Gains and options of the sliding-mode observer (docs/equations.md 1.5, 1.11; SI units).

    Channel order of the 3-vectors: yaw rate [rad/s], heading error [rad], lateral offset [m].
    ``mu*`` have the units of the channel per second, ``k_bar`` per second squared. The 1.11
    defaults are stated for dt = 1 ms and are used with dt_sub = period/n <= max_substep.
    """

    # [rad/s] eig(A-HC)
    poles: tuple[float, float, float, float] = param(
        (-10.0, -12.0, -14.0, -16.0), "observer poles [rad/s], 4 distinct negative values")
    speed_bin: float = 0.5                  # [m/s] H gain-scheduling bin width
    v_min: float = V_MIN                    # [m/s] coefficients evaluated at max(vx, v_min)
    # [s] longest Euler substep (1.11: dt = 1 ms)
    max_substep: float = param(
        1e-3, "longest Euler substep [s]", 1e-5, 0.1)
    # boundary layer, ~3x sensor noise (1.11)
    xi1: Vec3 = param(
        (0.01, 0.005, 0.05), "boundary layer per channel [rad/s, rad, m]")
    # adaptation threshold, 0 < xi0 <= xi1 (1.11: xi1/2)
    xi0: Vec3 = param(
        (0.005, 0.0025, 0.025), "adaptation threshold per channel, 0 < xi0 <= xi1")
    # initial switching gain (1.11)
    mu0: Vec3 = param(
        (1.0, 0.05, 0.2), "initial switching gains [rad/s^2, rad/s, m/s]")
    # lower clamp, 0.1*mu0 (1.11)
    mu_min: Vec3 = param(
        (0.1, 0.005, 0.02), "switching-gain lower clamp")
    mu_max_scale: float = 1.0               # mu_max = scale*xi1/dt_sub, scale < 2 (1.5)
    # [1/s^2] adaptation, K_i = k_bar_i*dt_sub (1.11)
    k_bar: Vec3 = param(
        (200.0, 5.0, 20.0), "adaptation gains [1/s^2]")
    # | 'vector_norm' (eq 13 literal), Issue C
    switching: str = param(
        'componentwise', "switching term form", choices=("componentwise", "vector_norm"))
    xi1_norm: float = 0.05                  # scalar layer of 'vector_norm' (mixed units)
    # [differs] Issue A's default is 'output' (Gamma = C'); 'steering_matched' is its 1.5 option,
    # the default here [proposed]. With 'output' the beta channel of the lumped fault is not
    # corrected (Issue B), and on the plant both seed-000 front-axle effects leave beta_hat near 0:
    # the case-1 steering gain x2 (sideslip 0.35 deg, beta_hat ~0.02 deg: RMS error 0.11 deg,
    # lag 0.17 s) and the front-tyre saturation of a 0.4 g corner (case 2 without the fault:
    # 0.6 deg bias, RMS 0.50 deg). Both act along [b1 b2]' (a front lateral-force error has
    # the ratio b1/b2 = Iz/(m*vx*lf) too): case 1 RMS 0.02 deg, lag -0.01 s; case 2 fault-free
    # 0.18 deg. Cost: a pure yaw-moment fault (case 2's sine) is partly mapped onto beta (case 2
    # RMS 0.85 deg, 0.67 with 'output'). Measured with ftc_tools.headless (passive_ftc).
    # | 'output' (Gamma = C', Issue A)
    injection_map: str = param(
        'steering_matched', "switching injection map Gamma", choices=("output", "steering_matched"))
    # eq 15' | 'product_crossing' (eq 15 literal)
    mu_law: str = param(
        'plestan', "switching-gain law", choices=("plestan", "product_crossing"))
    # | 'zoh' (module docstring, "Time index")
    measurement_hold: str = param(
        'foh', "measurement between samples", choices=("foh", "zoh"))

    def __post_init__(self) -> None:
        if len(self.poles) != 4 or len(set(self.poles)) != 4 \
                or not all(math.isfinite(p) and p < 0.0 for p in self.poles):
            raise ValueError(f'poles must be 4 distinct finite negative numbers, '
                             f'got {self.poles!r}')
        for name in ('xi1', 'xi0', 'mu0', 'mu_min', 'k_bar'):
            values = getattr(self, name)
            if len(values) != 3:
                raise ValueError(f'{name} must have 3 entries (yaw rate, heading, offset)')
            _positive(name, values)
        _positive('speed_bin, v_min, max_substep, xi1_norm',
                  (self.speed_bin, self.v_min, self.max_substep, self.xi1_norm))
        if any(x0 > x1 for x0, x1 in zip(self.xi0, self.xi1)):
            raise ValueError('eq 15 needs 0 < xi0 <= xi1 in every channel')
        if not 0.0 < self.mu_max_scale < 2.0:
            raise ValueError('mu_max_scale must be in (0, 2): the Euler boundary-layer loop '
                             'needs mu*dt/xi1 < 2 (docs/equations.md 1.5)')
        _choice('switching', self.switching, SWITCHING_MODES)
        _choice('injection_map', self.injection_map, INJECTION_MAPS)
        _choice('mu_law', self.mu_law, MU_LAWS)
        _choice('measurement_hold', self.measurement_hold, MEASUREMENT_HOLDS)


@dataclass(frozen=True)
class ObserverOutput:
    """
    One sample of an observer, valid at the measurement time t_k.

    x_hat: state estimate [beta, gamma, psi, e] [rad, rad/s, rad, m] (4,).
    output_error: e_y = C*x_hat - y_k (y_hat - y) [rad/s, rad, m] (3,).
    switching_gain: mu after the update [rad/s^2, rad/s, m/s] (3,); zeros for Luenberger.
    injection: mean correction rate over the last period, H*(y - y_hat) + Gamma*lambda_y
        for the SMO [units of x_dot] (4,); the "equivalent injection" of docs/equations.md 1.6,
        consumed by the TDE's 'injection' form. Zeros on the first sample.
    """

    x_hat: FloatArray
    output_error: FloatArray
    switching_gain: FloatArray
    injection: FloatArray = field(default_factory=lambda: np.zeros(4))


def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def output_injection_gain(c: Coefficients, poles: tuple[float, ...]) -> FloatArray:
    """
    H (4x3) with eig(A(c) - H*C) = poles (docs/equations.md 1.5, [proposed]).

    scipy.signal.place_poles(A', C', poles).gain_matrix' (YT method, not unique for 3
    outputs); at vx = 20 m/s and the default poles this is the H printed in docs/equations.md 1.5.
    """
    return scipy.signal.place_poles(A(c).T, C.T, np.asarray(poles)).gain_matrix.T


#: (coefficients, poles) -> H: the pole placement (about 40 ms) is the same for every
#: observer of one design and speed bin, and a campaign builds one observer per run
_GAINS: dict[tuple, FloatArray] = {}


def _placed_gain(c: Coefficients, poles: tuple[float, ...]) -> FloatArray:
    """output_injection_gain(c, poles) as a C-contiguous read-only (4, 3) float64 array,
    computed once per process for each (c, poles)."""
    key = (dataclasses.astuple(c), poles)
    h = _GAINS.get(key)
    if h is None:
        h = np.ascontiguousarray(output_injection_gain(c, poles), dtype=float)
        h.flags.writeable = False
        if len(_GAINS) >= 4096:
            _GAINS.clear()
        _GAINS[key] = h
    return h


def injection_map(c: Coefficients, mode: str) -> FloatArray:
    """
    Gamma (4x3) of lambda = Gamma*lambda_y (docs/equations.md 1.5 Issue A).

    'output': Gamma = C'. 'steering_matched': Gamma = [b1/b2 0 0; 1 0 0; 0 1 0; 0 0 1], i.e.
    the yaw-rate channel's switching term is also applied to beta in the ratio b1/b2 [s] of a
    steering-column fault g = [b1 b2 0 0]'*d_delta.
    """
    gamma = C.T.copy()
    if mode == 'steering_matched':
        gamma[0, 0] = c.b1 / c.b2
    elif mode != 'output':
        raise ValueError(f'injection_map {mode!r} is not allowed; allowed: '
                         f'{", ".join(INJECTION_MAPS)}')
    return gamma


def _as_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f'{name} must have {n} entries, got shape {np.shape(value)}')
    return a


class SlidingModeObserver:
    """
    Sliding-mode observer of eqs 12-15 stepped once per control period (module docstring).

    ``step(y_k, vx_k, rho_k, u_{k-1}, rear_steer=d_r_k)`` returns the estimate at t_k.
    Non-finite inputs are not integrated: the previous output is returned and
    ``invalid_inputs`` is incremented.
    """

    def __init__(self, design: DesignParams, params: SmoParams = SmoParams(),
                 period: float = 0.01, x0: Optional[ArrayLike] = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
        self.design = design
        self.params = params
        self.period = float(period)
        self.substeps = max(1, math.ceil(period / params.max_substep - 1e-9))
        self.dt_sub = self.period / self.substeps
        self._xi1 = np.asarray(params.xi1, dtype=float)
        self._xi0 = np.asarray(params.xi0, dtype=float)
        self._k = np.asarray(params.k_bar, dtype=float) * self.dt_sub
        self._mu_min = np.asarray(params.mu_min, dtype=float)
        layer = self._xi1 if params.switching == 'componentwise' \
            else np.full(3, params.xi1_norm)
        self.mu_max = params.mu_max_scale * layer / self.dt_sub
        if np.any(self._mu_min > self.mu_max):
            raise ValueError(f'mu_min {params.mu_min} exceeds mu_max = '
                             f'{tuple(self.mu_max)} at dt_sub = {self.dt_sub:g} s')
        # H per speed bin, C-contiguous float64 (4, 3) as smo_step takes it
        self._gains: dict[int, FloatArray] = {}
        k = np.zeros(K.N_CONST)
        k[K.K_XI1:K.K_XI1 + 3] = self._xi1
        k[K.K_XI0:K.K_XI0 + 3] = self._xi0
        k[K.K_K:K.K_K + 3] = self._k
        k[K.K_MU_MIN:K.K_MU_MIN + 3] = self._mu_min
        k[K.K_MU_MAX:K.K_MU_MAX + 3] = self.mu_max
        k[K.K_COMPONENTWISE] = params.switching == 'componentwise'
        k[K.K_PLESTAN] = params.mu_law == 'plestan'
        k[K.K_FOH] = params.measurement_hold == 'foh'
        k[K.K_STEERING_MATCHED] = params.injection_map == 'steering_matched'
        k[K.K_XI1_NORM] = params.xi1_norm
        k[K.K_V_MIN] = params.v_min
        k[K.K_SUBSTEPS] = self.substeps
        k[K.K_DT_SUB] = self.dt_sub
        k[K.K_DESIGN:K.K_DESIGN + 6] = (design.m, design.Iz, design.lf, design.lr, design.Cf,
                                        design.Cr)
        self._consts = k
        self._state = np.zeros(K.N_STATE)
        self.invalid_inputs = 0
        self.reset(x0)

    def reset(self, x0: Optional[ArrayLike] = None) -> None:
        """Forget the history; the next step() initialises from x0 (or [0, y] if None)."""
        start = None if x0 is None else _as_vector('x0', x0, 4)
        state = self._state
        state[:] = 0.0
        if start is not None:
            state[K.S_X0:K.S_X0 + 4] = start
            state[K.S_HAS_X0] = 1.0
        state[K.S_MU:K.S_MU + 3] = np.clip(np.asarray(self.params.mu0, dtype=float),
                                           self._mu_min, self.mu_max)
        self._last: Optional[ObserverOutput] = None
        self.invalid_inputs = 0

    def _gain(self, vx: float) -> FloatArray:
        p = self.params
        index = round(max(vx, p.v_min) / p.speed_bin)
        h = self._gains.get(index)
        if h is None:
            c = coefficients(self.design, max(index * p.speed_bin, p.v_min), p.v_min)
            h = _placed_gain(c, tuple(p.poles))
            self._gains[index] = h
        return h

    def gain(self, vx: float) -> FloatArray:
        """Output-injection gain H (4x3) used at speed vx (per speed bin, cached; a copy)."""
        return self._gain(vx).copy()

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the kernels :meth:`step` calls, on a
        scratch copy: a node calls it while it starts, so its first period does not stall
        in the compiler (ftc_common.stage_node)."""
        scratch = copy.deepcopy(self)
        for y0 in (0.0, 0.01):      # the first sample initialises, the second integrates
            scratch.step(np.array([y0, 0.0, 0.0]), 10.0, 0.0, np.zeros(2), rear_steer=0.0)

    def step(self, y: ArrayLike, vx: float, rho: float, u_prev: ArrayLike, *,
             rear_steer: float = 0.0) -> ObserverOutput:
        """
        Advance the estimate from t_{k-1} to t_k (eq 12 with 13 and 15', substepped).

        :param y: measured [yaw rate, heading error, lateral offset] at t_k [rad/s, rad, m]
        :param vx: measured forward speed at t_k [m/s]
        :param rho: path curvature at the projection of t_k [1/m]
        :param u_prev: command [delta_f, DeltaMz] applied over [t_{k-1}, t_k] [rad, N m]
        :param rear_steer: measured rear road-wheel angle d_r at t_k [rad], ISO (left
            positive); a known input B_rear*d_r held like y (module docstring). 0 = eq 11.
        :return: the estimate at t_k
        """
        y = _as_vector('y', y, 3)
        u = _as_vector('u_prev', u_prev, 2)
        y0, y1, y2 = yl = y.tolist()
        u0, u1 = u.tolist()
        rear = float(rear_steer)
        isfinite = math.isfinite
        if not (isfinite(y0) and isfinite(y1) and isfinite(y2) and isfinite(u0)
                and isfinite(u1) and isfinite(vx) and isfinite(rho) and isfinite(rear)):
            self.invalid_inputs += 1
            if self._last is None:
                raise ValueError('the first observer sample must be finite')
            return self._last
        vx = float(vx)
        injection = smo_step(self._state, self._consts, self._gain(vx), y0, y1, y2, vx,
                             float(rho), u0, u1, rear)
        state = self._state.tolist()
        return self._publish(state[K.S_X:K.S_X + 4], yl, state[K.S_MU:K.S_MU + 3],
                             list(injection))

    def _publish(self, x: list[float], y: list[float], mu: list[float],
                 injection: list[float]) -> ObserverOutput:
        # one read-only block [x_hat, e_y, mu, injection], the fields are views of it
        block = _frozen([*x, x[1] - y[0], x[2] - y[1], x[3] - y[2], *mu, *injection])
        out = ObserverOutput(x_hat=block[:4], output_error=block[4:7],
                             switching_gain=block[7:10], injection=block[10:])
        self._last = out
        return out


__all__ = ['INJECTION_MAPS', 'MEASUREMENT_HOLDS', 'MU_LAWS', 'ObserverOutput', 'SWITCHING_MODES',
           'SlidingModeObserver', 'SmoParams', 'injection_map', 'output_injection_gain']
