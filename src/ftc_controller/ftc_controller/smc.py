"""
Upper-layer sliding-mode path-following controller of seed 000 (Chen et al. 2019, eqs 17-22).

Equation numbers refer to docs/equations.md section 1 (seed 000). The controller works on the
design model of eq 11 (:mod:`ftc_common.design_model`), decoupled as in eq 17:

    x1 = [beta, gamma]' (lateral dynamics),  x2 = [psi, e]' (path errors),
    x1_dot = f1 + B1*u + g1,   x2_dot = f2,   u = [delta_f, DeltaMz]'.

Per period (docs/equations.md 1.9 steps 5-6):

* reference (1.7 [proposed]): x1r = [0, gamma_d]', gamma_d = vx*rho clamped to the friction
  limit |gamma_d| <= friction_margin*mu_road*g/vx; its derivative gamma_d_dot = vx*rho_f_dot
  comes from a first-order low-pass rho_f of the curvature (time constant rho_filter_tau),
  never from differencing the raw curvature (a curvature step of 0.01 1/m at 20 m/s gives a
  gamma_d_dot pulse of at most 1.9 rad/s^2 instead of a one-sample 20 rad/s^2);
* surface (18): s = (x1 - x1r) + k*(x2 - x2r), x2r = 0, with the surface matrix of 1.7
  k = [0 0; 2*zeta*wn  wn^2/vx] recomputed with vx (:func:`surface_matrix`), so that on s = 0
  beta = 0 and psi_ddot + 2*zeta*wn*psi_dot + wn^2*psi = 0;
* control (19, 20): u = u1 + B1^-1*u2 with the equivalent control
  u1 = B1^-1*(-f1 - k*f2 + x1r_dot) (20 [fix], default ``feedforward='fixed'``) or the printed
  u1 = B1^-1*(-f1 - k*f2) (``feedforward='literal'``); option ``explicit_compensation``
  (1.7 [proposed]) also cancels g1_hat in u1 and then uses tau = epsilon + tde_error_bound;
* switching term (21): u2 = -tau*s/max(||s||, xi2), tau = ||g1_hat|| + epsilon
  (``switching='vector_norm'``, default, as printed) or per channel
  u2_i = -tau_i*sat(s_i/xi2_i), tau_i = |g1_hat_i| + epsilon_i (``'componentwise'``);
* limits (1.9 step 6 [proposed]): |delta_f| <= steer_limit, |DeltaMz| <= yaw_moment_limit.

Rear steering (docs/equations.md 4.3 item 1, 4WS plant): ``step(..., rear_steer=d_r)`` takes the
measured rear road-wheel angle of the current sample as a KNOWN disturbance input of the
lateral dynamics, x1_dot = f1 + B1*u + B1_rear*d_r + g1 with B1_rear = [b4, b5]'
(:func:`ftc_common.design_model.B_rear`), and removes its effect in the equivalent control:
u1 = B1^-1*(-f1 - B1_rear*d_r - k*f2 + x1r_dot). The SMC does not command the rear axle; it
only stops treating it as an unknown (the fault estimator, told the same angle, then does not
report it as g either). d_r is the value measured at t_k, held (like the command) over
[t_k, t_k+1]: at 10 ms and the 0.5 rad/s rear rate limit it moves by at most 5 mrad within
the period. With d_r = 0 (default) the command is bit for bit eq 20.
Consequence in combined_ftc (measured with ftc_tools.headless on the seed-001 double lane
change, front efficiency 0.5 from 3.6 s, rear steering from the ||g_hat|| alarm at 3.76 s):
the SMC keeps its own surface dynamics, so for it the rear axle is a cancelled disturbance,
and a rear outer loop as fast as the paper's proposal (K0 = K1 = 4, wn 2 rad/s, half the
surface's wn) drives its angle to the 10 deg stop while the SMC saturates DeltaMz answering
it (max |e| 1.34 m, lane left at 4.99 s; 1.10 m at 5.12 s before the rear angle was known).
With the rear loop well below the surface (K0 = 0.25, K1 = 0.7: wn 0.5 rad/s, zeta 0.7) the
rear axle only takes the slow part, 0.258 m (passive_ftc 0.311, active_ftc 0.347 m); seed 000
case 2 0.161 m (passive 0.166). Not cancelling (d_r known to the observer and the estimator
only) softens the fight with the fast rear loop (0.86 m, still worse than either alone) and
loses the benefit with the slow one (0.39 m).

Lyapunov function (22): V2 = 0.5*s'*s. On the design model s_dot = u2 + g1 (minus g1_hat
with explicit compensation, plus x1r_dot - x1r_dot_used), so outside the layer
V2_dot = -tau*||s|| + s'*g1 <= -(tau - ||g1||)*||s|| < 0 whenever ||g1|| < tau.

Discrete boundary layer at the 10 ms control period (docs/equations.md 1.11: "check
tau*dt/xi2 << 1"). Inside the layer eq 21 is the linear feedback s_dot = -(tau/xi2)*s + g1,
a surface pole at -tau/xi2 [1/s], and s settles at ~g1*xi2/tau. With tau = ||g1_hat|| +
epsilon the pole grows with the fault estimate: 1.11's xi2 = 0.05 (or 0.03 here) and a
case-2 estimate ||g1_hat|| ~ 1.5-4 give 30-130 rad/s, i.e. tau*dt/xi2 = 0.3-1.3 at 10 ms, and
the 30 ms steering servo, the 20 ms motor lag and the one-period hold cannot follow it (on the
plant the commands chatter from ~25 rad/s on). The layer is therefore widened when needed,
xi2_eff = max(xi2, tau/layer_gain_max), which bounds tau*dt/xi2_eff <= layer_gain_max*dt
(= 0.2 by default) and leaves tau, hence (22) outside the layer, untouched ([proposed
here], the controller's analogue of the observer's mu_max = xi1/dt, 1.5). Inside the layer
the accuracy is then s ~ g1/layer_gain_max: the layer pole, not xi2 alone, sets it.

Units: s = [rad, rad/s]; the vector norm mixes them (docs/equations.md 4.1 item 4), so epsilon
and xi2 of ``vector_norm`` are numbers in those mixed units; ``componentwise`` keeps them
apart.

Sign conventions (docs/equations.md section 0): e > 0 left of the path, psi > 0 pointing left,
rho > 0 left turn, delta_f > 0 to the left, DeltaMz > 0 counter-clockwise. e > 0 raises s2,
which lowers the yaw-acceleration demand b2*delta_f + b3*DeltaMz: the controller turns right
(1.7 sign check).

Pure numpy and numba (the step is the compiled :func:`ftc_controller.smc_kernel.smc_step_kernel`,
tested equal to the matrix form of :mod:`ftc_controller.smc_reference`); no ROS imports (the
node wraps :class:`SlidingModeController`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import copy
import math
from typing import Final, Optional

from ftc_common.design_model import DesignParams
import numpy as np
from numpy.typing import NDArray
from ftc_common.params import param
from ftc_controller.smc_kernel import new_state, pack_constants, smc_step_kernel

FloatArray = NDArray[np.float64]

#: Gravitational acceleration [m/s^2] (docs/equations.md section 0, G_ACC).
G_ACC: Final[float] = 9.81
#: Allowed values of SmcParams.switching (eq 21 and its 1.7 component-wise option).
SWITCHING: Final[tuple[str, ...]] = ('vector_norm', 'componentwise')
#: Allowed values of SmcParams.feedforward (eq 20 [fix] and the printed form).
FEEDFORWARD: Final[tuple[str, ...]] = ('fixed', 'literal')


def _positive_pair(name: str, value: tuple[float, float]) -> tuple[float, float]:
    pair = tuple(float(v) for v in value)
    if len(pair) != 2 or not all(math.isfinite(v) and v > 0.0 for v in pair):
        raise ValueError(f'{name} must be two finite numbers > 0, got {value!r}')
    return pair  # type: ignore[return-value]


@dataclass(frozen=True)
class SmcParams:
    """
    Gains, layers and limits of the upper-layer SMC (SI units; docs/equations.md 1.7, 1.11).

    Defaults that differ from docs/equations.md 1.7/1.11 (which assume dt = 1 ms) are marked
    [differs], with the reason next to the field; ``mu_road`` is set by the node from the
    scenario.
    """

    # Surface matrix k = [0 0; 2*zeta*wn  wn^2/vx] (1.7 [proposed]).
    # [differs] 1.7 proposes wn = 2 rad/s. Inside the layer the surface error is
    # s2 ~ g1/(layer pole) and the offset it leaves is e ~ s2/k22 = s2*vx/wn^2, so a faster
    # surface shrinks the offset a persistent g1 (fault or tyre-model mismatch) leaves. On the
    # plant (ftc_tools.headless, passive_ftc, steering-matched observer) wn = 3 -> 4 gives
    # case 2 0.27 -> 0.17 m (fault-free 0.22 -> 0.16 m), case 1 0.075 -> 0.048 m (wn = 2 -> 3
    # had halved it before), while the observer poles {-10..-16} (1.5) stay 2.5-4x faster and
    # the layer pole (20 rad/s) 5x faster. Sensor noise enters through k22 ~ wn^2: with noise
    # of ~xi1/3 per channel the DeltaMz period-to-period jitter on case 1 grows 280 -> 400 N m
    # rms. wn = 2 (or 3) is one parameter away.
    # [rad/s] path-error natural frequency on s = 0
    wn: float = param(4.0, "path-error natural frequency on the surface [rad/s]", 0.1, 20.0)
    # [-] path-error damping on s = 0
    zeta: float = param(0.9, "path-error damping on the surface [-]", 0.1, 5.0)
    # Switching term (21). 'vector_norm': scalar epsilon and xi2 in the mixed units of s.
    switching: str = param(
        'vector_norm', "switching term form", choices=("vector_norm", "componentwise"))
    # [differs] 1.11 (dt = 1 ms) gives epsilon = 0.1, xi2 = 0.05: a layer pole
    # epsilon/xi2 = 2 rad/s when g1_hat = 0, too slow against the plant's model mismatch
    # (fault-free lane change with g_hat = 0 on the plant: 0.23 m; 0.10 m with 0.3/0.03).
    # 0.3/0.03 puts it at 10 rad/s, half of layer_gain_max, so a fault estimate still
    # raises the gain (the passive FTC of the paper) and "without FTC" stays distinct.
    # [mixed] tau = ||g1_hat|| + epsilon
    epsilon: float = param(0.3, "tau = ||g1_hat|| + epsilon [mixed units]", 1e-6, 100.0)
    # [mixed] boundary-layer thickness on ||s||
    xi2: float = param(0.03, "boundary-layer thickness on ||s|| [mixed units]", 1e-6, 10.0)
    # 'componentwise': per channel [s1 = beta channel, s2 = yaw channel] (1.7 option).
    # [differs] 1.11: epsilon [0.02, 0.2], xi2 [0.005, 0.02], poles 4 and 10 rad/s; the beta
    # pole is raised to 10 rad/s as in the vector form.
    # [rad/s, rad/s^2]
    epsilon_componentwise: tuple[float, float] = param(
        (0.05, 0.2), "componentwise epsilon [rad/s, rad/s^2]")
    # [rad, rad/s]
    xi2_componentwise: tuple[float, float] = param(
        (0.005, 0.02), "componentwise layer [rad, rad/s]")
    # [proposed here] upper bound of the layer pole tau/xi2_eff (the layer is widened beyond
    # it, module docstring): tau*dt/xi2_eff <= 0.2 at dt = 10 ms. On the plant (case 2,
    # fault estimate from the true state) DeltaMz starts to chatter between 25 and 27 rad/s
    # (already at 25 with a 0.1 s-lagged beta_hat); 20 keeps a 25 % margin. Raising it
    # trades chatter for accuracy (case 2: 0.29 m at 20, 0.24 m at 25, 0.13 m unwidened
    # with DeltaMz chattering by ~1.4 kN m per period).
    # [1/s]
    layer_gain_max: float = param(
        20.0, "largest layer gain tau/xi2 before the layer widens [1/s]", 0.1, 1000.0)
    # Equivalent control (20): 'fixed' adds x1r_dot = [0, gamma_d_dot]', 'literal' omits it.
    feedforward: str = param('fixed', "equivalent control", choices=("fixed", "literal"))
    # 1.7 [proposed]: u1 also cancels g1_hat; tau is then epsilon + tde_error_bound.
    explicit_compensation: bool = param(
        False, "u1 also cancels g1_hat (docs/equations.md 1.7 option)")
    # [mixed] only used with explicit_compensation
    tde_error_bound: float = param(
        0.0, "tau = epsilon + this with explicit compensation", 0.0, 100.0)
    # Reference yaw rate (1.7 [proposed]).
    # [s] low-pass of rho for gamma_d_dot
    rho_filter_tau: float = param(0.1, "low pass of the curvature for gamma_d_dot [s]", 1e-3, 10.0)
    # [-] road friction for the gamma_d clamp (node: scenario)
    mu_road: float = param(
        1.0, "road friction for the reference yaw-rate clamp [-]", 0.05, 2.0)
    # [-] |gamma_d| <= friction_margin*mu_road*g/vx
    friction_margin: float = param(0.85, "|gamma_d| <= margin*mu_road*g/vx [-]", 0.1, 1.5)
    # Limits (1.9 step 6 [proposed]).
    steer_limit: float = param(0.5, "|delta_f| limit [rad]", 0.01, 1.0)          # [rad] |delta_f|
    # [N m] |DeltaMz| (= b_s*4*T_max/r)
    yaw_moment_limit: float = param(
        5000.0, "|DeltaMz| limit [N m]", 1.0, 1e5)
    v_min: float = 1.0                # [m/s] the design model ~ 1/vx: below, designed at v_min
    g: float = G_ACC                  # [m/s^2]

    def __post_init__(self) -> None:
        if self.switching not in SWITCHING:
            raise ValueError(f'switching must be one of {SWITCHING}, got {self.switching!r}')
        if self.feedforward not in FEEDFORWARD:
            raise ValueError(f'feedforward must be one of {FEEDFORWARD}, '
                             f'got {self.feedforward!r}')
        if not isinstance(self.explicit_compensation, bool):
            raise ValueError('explicit_compensation must be a bool')
        positive = ('wn', 'zeta', 'epsilon', 'xi2', 'layer_gain_max', 'rho_filter_tau',
                    'mu_road', 'friction_margin', 'steer_limit', 'yaw_moment_limit', 'v_min',
                    'g')
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.tde_error_bound) and self.tde_error_bound >= 0.0):
            raise ValueError(f'tde_error_bound must be finite and >= 0, '
                             f'got {self.tde_error_bound!r}')
        object.__setattr__(self, 'epsilon_componentwise',
                           _positive_pair('epsilon_componentwise', self.epsilon_componentwise))
        object.__setattr__(self, 'xi2_componentwise',
                           _positive_pair('xi2_componentwise', self.xi2_componentwise))


@dataclass(frozen=True)
class SmcOutput:
    """
    One control period's upper-layer commands (docs/equations.md 1.9 steps 5-6).

    front_steer: delta_f [rad], ISO (left positive), after the steer limit.
    yaw_moment: DeltaMz [N m], CCW positive, after the yaw-moment limit; it is recomputed
        with the limited delta_f (B1 is lower triangular), so the yaw channel stays decoupled
        when only the steering saturates.
    surface: s = [s1 (beta channel) [rad], s2 (yaw channel) [rad/s]] of eq 18 (read-only).
    tau: switching gain of eq 21 (vector_norm); componentwise: ||[tau_1, tau_2]||.
    reference_yaw_rate: gamma_d [rad/s] after the friction clamp.
    saturated: delta_f or DeltaMz was limited this period.
    tau_components: per-channel gains [tau_1, tau_2] (vector_norm: [tau, tau]).
    layer: effective boundary-layer thickness(es) used [xi2_eff_1, xi2_eff_2].
    in_layer: the surface was inside the (effective) boundary layer.
    reference_yaw_rate_dot: gamma_d_dot [rad/s^2] from the filtered curvature (also
        reported with feedforward='literal', where it is not used).
    held: the inputs were not finite; this is the previous output repeated.
    """

    front_steer: float
    yaw_moment: float
    surface: FloatArray
    tau: float
    reference_yaw_rate: float
    saturated: bool
    tau_components: FloatArray = field(default_factory=lambda: np.zeros(2))
    layer: FloatArray = field(default_factory=lambda: np.zeros(2))
    in_layer: bool = True
    reference_yaw_rate_dot: float = 0.0
    held: bool = False


def surface_matrix(params: SmcParams, vx: float) -> FloatArray:
    """
    Surface matrix k of eq 18, 1.7 [proposed]: k = [0 0; 2*zeta*wn  wn^2/vx].

    Units: k21 [1/s], k22 [rad/(m s)]. With k11 = k12 = 0 the path dynamics on s = 0 have the
    characteristic polynomial lambda^2 + 2*zeta*wn*lambda + wn^2 (see
    :func:`sliding_characteristic_polynomial`). ``vx`` is floored at params.v_min.
    """
    v = max(vx, params.v_min)
    return np.array([[0.0, 0.0], [2.0 * params.zeta * params.wn, params.wn**2 / v]])


def sliding_characteristic_polynomial(k: FloatArray, vx: float) -> FloatArray:
    """
    Coefficients [1, c1, c0] of the psi/e dynamics on s = 0 with gamma_d = vx*rho (1.7).

    [psi_dot; e_dot] = [-k21  -k22; vx*(1 - k11)  -vx*k12]*[psi; e], hence
    lambda^2 + (k21 + vx*k12)*lambda + vx*(k21*k12 + k22*(1 - k11)).
    """
    k11, k12, k21, k22 = float(k[0, 0]), float(k[0, 1]), float(k[1, 0]), float(k[1, 1])
    return np.array([1.0, k21 + vx * k12, vx * (k21 * k12 + k22 * (1.0 - k11))])


def yaw_rate_limit(params: SmcParams, vx: float) -> float:
    """Friction limit of the reference yaw rate friction_margin*mu_road*g/vx [rad/s] (1.7)."""
    return params.friction_margin * params.mu_road * params.g / max(vx, params.v_min)


class SlidingModeController:
    """
    Decoupled SMC of seed 000 (eqs 17-22) producing [delta_f, DeltaMz] every period.

    State: the low-pass-filtered curvature rho_f (for gamma_d_dot) and the last output. The
    filter starts, after :meth:`reset`, at the curvature the vehicle is driving,
    gamma_measured/vx (clamped like gamma_d): a run that starts on an arc from a straight
    drive then gets the same smooth feed-forward as an arc entry, and a restart in steady
    cornering gets none.
    """

    def __init__(self, design: DesignParams, params: SmcParams = SmcParams(),
                 period: float = 0.01) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
        self._design = design
        self._params = params
        self._period = float(period)
        self._consts = pack_constants(design, params, self._period)
        self._state = new_state()  # curvature filter rho_f and the last output (smc_kernel)
        self._last: Optional[SmcOutput] = None
        self.invalid_inputs = 0  # count of periods with non-finite inputs since reset()

    @property
    def params(self) -> SmcParams:
        """Current parameters."""
        return self._params

    @property
    def design(self) -> DesignParams:
        """Design-model parameters (eq 11)."""
        return self._design

    @property
    def period(self) -> float:
        """Control period dt [s]."""
        return self._period

    def set_params(self, params: SmcParams) -> None:
        """Replace the parameters; the filter state and the last output are kept."""
        self._params = params
        self._consts = pack_constants(self._design, params, self._period)

    def reset(self) -> None:
        """Forget the curvature filter, the last output and the invalid-input count."""
        self._state[:] = new_state()
        self._last = None
        self.invalid_inputs = 0

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the kernels :meth:`step` calls, on a
        scratch copy: a node calls it while it starts, so its first period does not stall
        in the compiler (ftc_common.stage_node)."""
        copy.deepcopy(self).step(np.zeros(4), 10.0, 0.0, np.zeros(4), rear_steer=0.0)

    def step(self, x_c: FloatArray, vx: float, rho: float, g_hat: FloatArray, *,
             rear_steer: float = 0.0) -> SmcOutput:
        """
        Compute [delta_f, DeltaMz] for one period (docs/equations.md 1.9 step 5-6).

        :param x_c: controller state [beta_hat (observer) [rad], gamma (measured) [rad/s],
            psi (heading error) [rad], e (lateral offset) [m]]
        :param vx: forward speed [m/s] (the model is designed at max(vx, v_min))
        :param rho: path curvature at the foot point [1/m], left turn positive
        :param g_hat: lumped-fault estimate (4,) of the time-delay estimator (eq 16), units of
            x_dot; only g1_hat = g_hat[:2] is used (g2 = 0, docs/equations.md 4.1 item 8).
            Zeros give the "without FTC" variant (tau = epsilon, 1.10).
        :param rear_steer: measured rear road-wheel angle d_r [rad], ISO (left positive): a
            known input whose effect B1_rear*d_r the equivalent control removes (module
            docstring); 0 = eq 20 unchanged.
        :return: the commands; if any input is not finite, the previous output with held=True
            (zero commands before the first valid period), the filter not advanced and
            ``invalid_inputs`` incremented
        """
        beta, gamma, psi, e = _four_floats(x_c)
        g0, g1, _, _ = _four_floats(g_hat)
        # reference (1.7), surface (18), switching term (21), equivalent control (19, 20) and
        # limits (1.9 step 6) on floats: the operations of the matrix form, in smc_kernel
        (delta, moment, s0, s1, tau, gamma_d, saturated, tau0, tau1, xi0, xi1, in_layer,
         gamma_d_dot, held) = smc_step_kernel(self._consts, self._state, beta, gamma, psi, e,
                                              g0, g1, float(vx), float(rho), float(rear_steer))
        if held:
            self.invalid_inputs += 1
            last = self._last or SmcOutput(0.0, 0.0, np.zeros(2), 0.0, 0.0, False)
            return replace(last, held=True)
        block = np.array((s0, s1, tau0, tau1, xi0, xi1))  # read-only, the arrays are views
        block.setflags(write=False)
        # SmcOutput(...) without the frozen __init__'s per-field object.__setattr__: its
        # __dict__ is exactly its fields (checked by the tests against the dataclass __init__)
        out = _new_output(SmcOutput)
        _set_attr(out, '__dict__', {
            'front_steer': delta, 'yaw_moment': moment, 'surface': block[0:2], 'tau': tau,
            'reference_yaw_rate': gamma_d, 'saturated': saturated, 'tau_components': block[2:4],
            'layer': block[4:6], 'in_layer': in_layer, 'reference_yaw_rate_dot': gamma_d_dot,
            'held': False})
        self._last = out
        return out


_new_output = object.__new__
_set_attr = object.__setattr__
_FLOAT64 = np.dtype(np.float64)


def _four_floats(a: FloatArray) -> list[float]:
    """np.asarray(a, dtype=float).reshape(4) as Python floats (a float64 array of shape (4,),
    the usual input, without the conversion's cost)."""
    if type(a) is np.ndarray and a.dtype is _FLOAT64 and a.shape == (4,):
        return a.tolist()
    return np.asarray(a, dtype=float).reshape(4).tolist()
