"""The first-order low pass of the stages and features, discretised once.

A first-order lag y_dot = (u - y)/tau fed with u held over each period dt (ZOH) is, exactly,

    y_k+1 = y_k + a (u_k - y_k),    a = 1 - exp(-dt/tau)  (``lag_gain``; 1 for tau = 0),

used by the fault estimator's g_hat filter (docs/equations.md 1.6), the SMC's curvature
filter (1.7) and, with a rate limit on the increment, the servo and motor models of the
detection features (a rate-limited first-order servo, ``fault_monitor.features``).
"""
from __future__ import annotations

import math


def lag_gain(period: float, tau: float) -> float:
    """a = 1 - exp(-period/tau) of a ZOH-exact first-order lag (1: no filter, for tau = 0);
    computed as -expm1(-period/tau), exact to the last bit also for tau >> period."""
    if tau < 0.0 or not math.isfinite(tau) or not (period > 0.0):
        raise ValueError(f'a first-order lag needs period > 0 and 0 <= tau < inf, got '
                         f'period {period!r}, tau {tau!r}')
    return -math.expm1(-period / tau) if tau > 0.0 else 1.0


def lag_step(y: float, u: float, a: float) -> float:
    """One period of the lag: y + a (u - y) (``a`` from :func:`lag_gain`)."""
    return y + a * (u - y)
