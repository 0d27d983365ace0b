"""
Time-delay estimation (TDE) of the lumped fault g(t) of seed 000, eq 16.

The fault g in x_dot = f(x, t) + B*u + g(t) (eq 11) is taken equal to its value one period
ago and recovered from the observer's estimate (docs/equations.md 1.6)::

    g_hat(t) = g(t - dt)
             ~ (x_hat(t - dt) - x_hat(t - 2*dt))/dt - f(x_hat, t - dt) - B*u(t - dt)       (16)

With dt = the control period and samples k (t_k = k*dt), ``step()`` at sample k receives
x_hat_k (published by the observer at t_k), vx_k, rho_k and u_{k-1}, and forms

* ``form='paper'`` (default, eq 16 as printed)::

      g_hat_k = (x_hat_{k-1} - x_hat_{k-2})/dt - f(x_hat_{k-1}; vx_{k-1}, rho_{k-1})
                - B(vx_{k-1})*u_{k-1}

  i.e. eq 16 at t = t_k: u(t - dt) is the command computed at t_{k-1}. (Over the
  differenced interval [t_{k-2}, t_{k-1}] the plant actually held u_{k-2}; the printed
  pairing therefore carries an error -B*(u_{k-1} - u_{k-2}), small for smooth commands.)
  x_hat_k is stored but enters only at the next sample, so the first two calls return zeros.

* ``form='injection'`` (docs/equations.md 1.6, "equivalent injection"): g_hat_k = the observer's
  mean correction rate over [t_{k-1}, t_k] (``ObserverOutput.injection``: H*(y - y_hat) +
  Gamma*lambda_y averaged over the substeps). For a single forward-Euler observer step this
  equals (x_hat_k - x_hat_{k-1})/dt - f(x_hat_{k-1}) - B*u_{k-1} exactly, i.e. the same
  identity as eq 16 one period fresher; with the SMO's substeps it differs by O(dt).

Rear steering (docs/equations.md 4.3 item 1, 4WS plant): ``step(..., rear_steer=d_r_k)`` passes
the rear road-wheel angle measured at t_k, a known input of the model, x_dot = f + B*u +
B_rear*d_r + g. The paper form subtracts its effect over the differenced interval
[t_{k-2}, t_{k-1}], B_rear(vx_{k-1})*(d_r_{k-2} + d_r_{k-1})/2: the interval mean of the line
between the two samples, which is what the SMO (default 'foh') and the Luenberger observer
integrate over that interval, so a rear angle the observer has predicted is not reported as
a fault. (With the SMO's 'zoh' the observer holds d_r_{k-1} instead: an error
B_rear*(d_r_{k-1} - d_r_{k-2})/2, at most ~0.1 rad/s^2 at the 0.5 rad/s rear rate limit.)
The 'injection' form needs nothing: the observer's injection already excludes known inputs,
so the argument is only checked for finiteness there. With d_r = 0 (default) the estimate
is bit for bit the one without the argument.

Optional first-order low pass (docs/equations.md 1.6 [proposed], tau_g = 0.02 s, default on)
against switching chatter, discretised exactly at the period: g_f += (1 - exp(-dt/tau))*(g
- g_f), started at the first estimate; ``lowpass_tau = 0`` turns it off.

Units of g_hat are those of x_dot: [rad/s, rad/s^2, rad/s, m/s]. The estimate is the
disturbance level at the control level, not the physical fault size [paper]: a yaw moment
disturbance M_d appears as g_hat[1] = M_d/Iz.

The period step runs in the numba kernel :func:`ftc_observer.fault_estimator_kernel.tde_step`
(history, filter state and constants in float64 arrays owned by the estimator). Pure
numpy/numba, no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import copy
import math
from typing import Optional

from ftc_common.design_model import DesignParams, V_MIN
import numpy as np
from numpy.typing import ArrayLike, NDArray
from ftc_common.params import param
from ftc_common.filters import lag_gain
from ftc_observer import fault_estimator_kernel as K
from ftc_observer.fault_estimator_kernel import tde_step

FloatArray = NDArray[np.float64]

TDE_FORMS = ('paper', 'injection')


@dataclass(frozen=True)
class TdeParams:
    """Form and filtering of the time-delay fault estimator (docs/equations.md 1.6, eq 16)."""

    # 'paper' (eq 16 as printed) | 'injection' (1.6)
    form: str = param(
        'paper', "eq 16 as printed (paper) or with the observer injection (injection)", choices=("paper", "injection"))
    # [s] first-order low pass on g_hat; 0 = off (1.6: 0.02 s)
    lowpass_tau: float = param(
        0.02, "low-pass time constant on g_hat [s], 0 = off", 0.0, 10.0)
    v_min: float = V_MIN        # [m/s] model coefficients evaluated at max(vx, v_min)

    def __post_init__(self) -> None:
        if self.form not in TDE_FORMS:
            raise ValueError(f'form {self.form!r} is not allowed; allowed: {", ".join(TDE_FORMS)}')
        if not (math.isfinite(self.lowpass_tau) and self.lowpass_tau >= 0.0):
            raise ValueError(f'lowpass_tau must be finite and >= 0, got {self.lowpass_tau!r}')
        if not (math.isfinite(self.v_min) and self.v_min > 0.0):
            raise ValueError(f'v_min must be finite and > 0, got {self.v_min!r}')


class TimeDelayEstimator:
    """
    Eq 16 fault estimate g_hat (4,), stepped once per control period (module docstring).

    Non-finite inputs are skipped: the previous estimate is returned, nothing is stored, and
    ``invalid_inputs`` is incremented.
    """

    def __init__(self, design: DesignParams, params: TdeParams = TdeParams(),
                 period: float = 0.01) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and > 0, got {period!r}')
        self.design = design
        self.params = params
        self.period = float(period)
        self._alpha = lag_gain(self.period, params.lowpass_tau)   # 1: filter off
        k = np.zeros(K.N_CONST)
        k[K.K_DESIGN:K.K_DESIGN + 6] = (design.m, design.Iz, design.lf, design.lr, design.Cf,
                                        design.Cr)
        k[K.K_V_MIN] = params.v_min
        k[K.K_PERIOD] = self.period
        k[K.K_ALPHA] = self._alpha
        k[K.K_INJECTION] = params.form == 'injection'
        self._consts = k
        self._state = np.zeros(K.N_STATE)
        self.reset()

    def reset(self) -> None:
        """Forget the history and the filter state (the next estimates are zeros again)."""
        self._state[:] = 0.0
        self.invalid_inputs = 0

    @property
    def ready(self) -> bool:
        """True once the estimator has produced a (non-placeholder) estimate."""
        return bool(self._state[K.S_HAS_G] != 0.0)

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the kernels :meth:`step` calls, on a
        scratch copy: a node calls it while it starts, so its first period does not stall
        in the compiler (ftc_common.stage_node)."""
        scratch = copy.deepcopy(self)
        for _ in range(3):          # enough history for eq 16
            scratch.step(np.zeros(4), 10.0, 0.0, np.zeros(2), np.zeros(4), rear_steer=0.0)

    def step(self, x_hat: ArrayLike, vx: float, rho: float, u_prev: ArrayLike,
             injection: Optional[ArrayLike] = None, *, rear_steer: float = 0.0) -> FloatArray:
        """
        Fault estimate at sample k (eq 16, see the module docstring for the indices).

        :param x_hat: observer estimate at t_k [beta, gamma, psi, e] (4,)
        :param vx: measured forward speed at t_k [m/s]
        :param rho: path curvature at t_k [1/m]
        :param u_prev: command [delta_f, DeltaMz] of t_{k-1}, applied over [t_{k-1}, t_k]
        :param injection: ObserverOutput.injection of sample k (4,); required by 'injection'
        :param rear_steer: measured rear road-wheel angle d_r at t_k [rad], ISO (left
            positive); known input (module docstring). 0 = eq 16 unchanged.
        :return: g_hat [rad/s, rad/s^2, rad/s, m/s] (4,); zeros until enough history
        """
        x = np.asarray(x_hat, dtype=float).reshape(-1)
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        rear = float(rear_steer)
        if x.shape != (4,) or u.shape != (2,):
            raise ValueError(f'x_hat needs 4 and u_prev 2 entries, got {x.shape}, {u.shape}')
        i0 = i1 = i2 = i3 = 0.0
        if self.params.form == 'injection':
            if injection is None:
                raise ValueError("form 'injection' needs the observer's injection")
            inj = np.asarray(injection, dtype=float).reshape(-1)
            if inj.shape != (4,):
                raise ValueError(f'injection needs 4 entries, got {inj.shape}')
            i0, i1, i2, i3 = inj.tolist()
        x0, x1, x2, x3 = x.tolist()
        u0, u1 = u.tolist()
        if not tde_step(self._state, self._consts, x0, x1, x2, x3, float(vx), float(rho), u0,
                        u1, rear, i0, i1, i2, i3):
            self.invalid_inputs += 1
        return self._output()

    def _output(self) -> FloatArray:
        # zeros until ready (the kernel leaves S_G at 0 until the first estimate)
        return self._state[K.S_G:K.S_G + 4].copy()


__all__ = ['TDE_FORMS', 'TdeParams', 'TimeDelayEstimator']
