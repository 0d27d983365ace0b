"""
Design model of seed 000 (Chen et al. 2019): single-track + path-following model, eq 11.

Shared by the sliding-mode observer, the time-delay fault estimator and the sliding-mode
controller, so all three use one set of coefficients (docs/equations.md 1.2-1.4, 1.7)::

    x_dot = f(x, t) + B*u + g(t),   y = C*x                                       (11)
    x = [beta, gamma, psi, e]'  [rad, rad/s, rad, m]
    u = [delta_f, DeltaMz]'     [rad, N m]
    y = [gamma, psi, e]'
    f(x, t) = [a1*beta + a2*gamma;  a3*beta + a4*gamma;  gamma - vx*rho;  vx*(psi + beta)]
    B = [b1 0; b2 b3; 0 0; 0 0],  C = [0_(3x1) I_3]

with (eqs 6, 7, Table 1 stiffnesses read as AXLE stiffnesses, docs/equations.md 1.2)::

    a1 = -(Cf + Cr)/(m*vx)                a2 = -(1 + (Cf*lf - Cr*lr)/(m*vx^2))
    a3 = (Cr*lr - Cf*lf)/Iz               a4 = -(Cf*lf^2 + Cr*lr^2)/(Iz*vx)
    b1 = Cf/(m*vx)   b2 = Cf*lf/Iz   b3 = 1/Iz

Decoupled form (eq 17): x1 = [beta, gamma]' with x1_dot = f1 + B1*u + g1, B1 = [b1 0; b2 b3].

Rear steering (docs/equations.md 4.3 item 1, only when seed 000 runs on the 4WS plant): eq 11 has
no rear angle. With the measured rear road-wheel angle d_r as a KNOWN input, the rear slip
angle becomes alpha_r = d_r - beta + lr*gamma/vx (eq 5 with d_r), which adds one input
column (:func:`B_rear`, tyre factor already in Cr)::

    x_dot = f(x, t) + B*u + B_rear*d_r + g(t),  B_rear = [b4, b5, 0, 0]'
    b4 = Cr/(m*vx)  [1/s],   b5 = -Cr*lr/Iz  [1/s^2]

d_r > 0 (rear wheels turned left, ISO) pushes the rear axle left: beta_dot up, yaw rate down
(in-phase rear steer reduces the yaw rate). With d_r = 0 the model is eq 11 unchanged.

Speed clamp: the coefficients scale with 1/vx and 1/vx^2 (single-track model valid for
vx > 0 only), so :func:`coefficients` evaluates them at ``max(vx, v_min)``, v_min = 1 m/s
by default (:data:`V_MIN`). The clamped speed is stored in :attr:`Coefficients.vx` and is
also the speed of the kinematic rows of f (psi_dot, e_dot), so f, A = df/dx and B always
describe one consistent linear model. Below ~5 m/s the model is poor anyway (small-angle
slip angles, constant vx); the clamp only keeps the numbers finite at standstill.

Conventions: docs/equations.md section 0 (ISO frame, left positive, rho > 0 for a left turn,
e > 0 left of the path, psi = vehicle heading - path tangent). Pure numpy, no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Lowest speed the coefficients are evaluated at [m/s] (see the module docstring).
V_MIN: Final[float] = 1.0

#: Output matrix C = [0_(3x1) I_3] of eq 11: y = [gamma, psi, e] (read-only).
C: Final[FloatArray] = np.hstack([np.zeros((3, 1)), np.eye(3)])
C.flags.writeable = False

#: State and output names in eq 11 order.
STATE_NAMES: Final[tuple[str, ...]] = ('beta', 'gamma', 'psi', 'e')
OUTPUT_NAMES: Final[tuple[str, ...]] = ('gamma', 'psi', 'e')


@dataclass(frozen=True)
class DesignParams:
    """
    Vehicle data of the design model (SI units), seed 000 Table 1 by default.

    ``Cf``, ``Cr`` are AXLE cornering stiffnesses, i.e. already multiplied by the
    tyre_factor of docs/equations.md 1.2 (see :meth:`from_vehicle`). ``bf``, ``br``, ``r`` and
    ``h`` are not used by eq 11 itself; they travel with the model for the allocation
    (eqs 3', 29) so that every seed-000 block is built from one object.
    """

    m: float = 800.0        # [kg] vehicle mass
    Iz: float = 1000.0      # [kg m^2] yaw moment of inertia
    lf: float = 0.795       # [m] CG to front axle
    lr: float = 0.975       # [m] CG to rear axle
    Cf: float = 60000.0     # [N/rad] front AXLE cornering stiffness (after tyre_factor)
    Cr: float = 40000.0     # [N/rad] rear AXLE cornering stiffness (after tyre_factor)
    bf: float = 0.775       # [m] front half tread
    br: float = 0.775       # [m] rear half tread
    r: float = 0.245        # [m] effective wheel radius
    h: float = 0.50         # [m] CG height (docs/equations.md 1.11)

    def __post_init__(self) -> None:
        for name in ('m', 'Iz', 'lf', 'lr', 'Cf', 'Cr', 'bf', 'br', 'r', 'h'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'DesignParams.{name} must be a finite number > 0, '
                                 f'got {value!r}')

    @classmethod
    def from_vehicle(cls, p: Any) -> 'DesignParams':
        """
        Build from any object with vehicle attributes (duck-typed, e.g. VehicleParams).

        Reads p.m, p.Iz, p.lf, p.lr, p.Cf, p.Cr, p.tyre_factor, p.bf, p.br, p.r, p.h; the
        axle stiffnesses are tyre_factor*Cf and tyre_factor*Cr (docs/equations.md 1.2).
        """
        factor = float(p.tyre_factor)
        return cls(m=float(p.m), Iz=float(p.Iz), lf=float(p.lf), lr=float(p.lr),
                   Cf=factor * float(p.Cf), Cr=factor * float(p.Cr), bf=float(p.bf),
                   br=float(p.br), r=float(p.r), h=float(p.h))


@dataclass(frozen=True)
class Coefficients:
    """
    Coefficients a1..a4, b1..b3 of eq 11 at speed vx (units in the module docstring).

    ``vx`` is the speed they were evaluated at, after the clamp vx >= v_min [m/s].
    """

    a1: float  # [1/s]
    a2: float  # [-]
    a3: float  # [1/s^2]
    a4: float  # [1/s]
    b1: float  # [1/s]
    b2: float  # [1/s^2]
    b3: float  # [1/(kg m^2)]
    vx: float  # [m/s]
    # Rear-steer column B_rear = [b4, b5, 0, 0]' (docs/equations.md 4.3 item 1). Filled in by
    # coefficients(); the 0.0 defaults only keep hand-built Coefficients(a1..vx) valid (for
    # those a rear angle has no effect).
    b4: float = 0.0  # [1/s] Cr/(m*vx)
    b5: float = 0.0  # [1/s^2] -Cr*lr/Iz


def coefficients(p: DesignParams, vx: float, v_min: float = V_MIN) -> Coefficients:
    """
    Coefficients of eq 11 (from eqs 6, 7) at forward speed max(vx, v_min).

    a1 = -(Cf+Cr)/(m*vx), a2 = -(1 + (Cf*lf - Cr*lr)/(m*vx^2)), a3 = (Cr*lr - Cf*lf)/Iz,
    a4 = -(Cf*lf^2 + Cr*lr^2)/(Iz*vx), b1 = Cf/(m*vx), b2 = Cf*lf/Iz, b3 = 1/Iz, and the
    rear-steer column b4 = Cr/(m*vx), b5 = -Cr*lr/Iz (docs/equations.md 4.3 item 1).
    A non-finite vx raises ValueError (a NaN would otherwise pass the clamp silently).
    """
    if not math.isfinite(vx):
        raise ValueError(f'vx must be finite, got {vx!r}')
    a1, a2, a3, a4, b1, b2, b3, v, b4, b5 = coefficients_kernel(
        p.m, p.Iz, p.lf, p.lr, p.Cf, p.Cr, float(vx), v_min)
    # Called several times per control period: filled in like Coefficients(...) would, without
    # the per-field object.__setattr__ of the frozen dataclass's __init__ (same fields/values).
    out = object.__new__(Coefficients)
    out.__dict__.update(a1=a1, a2=a2, a3=a3, a4=a4, b1=b1, b2=b2, b3=b3, vx=v, b4=b4, b5=b5)
    return out


@njit(cache=True)
def coefficients_kernel(m: float, iz: float, lf: float, lr: float, cf: float, cr: float,
                        vx: float, v_min: float) -> tuple[float, float, float, float, float,
                                                          float, float, float, float, float]:
    """:func:`coefficients` as a compiled kernel (callable from other numba kernels):
    (a1, a2, a3, a4, b1, b2, b3, vx, b4, b5) at max(vx, v_min) of the design model
    (m, Iz, lf, lr, Cf, Cr) (eq 11 from eqs 6, 7; docs/equations.md 4.3 item 1). The caller
    checks that vx is finite."""
    v = max(vx, v_min)
    return (-(cf + cr) / (m * v),
            -(1.0 + (cf * lf - cr * lr) / (m * v * v)),
            (cr * lr - cf * lf) / iz,
            -(cf * lf * lf + cr * lr * lr) / (iz * v),
            cf / (m * v),
            cf * lf / iz,
            1.0 / iz,
            v,
            cr / (m * v),
            -cr * lr / iz)


def f(x: FloatArray, rho: float, c: Coefficients) -> FloatArray:
    """
    Drift f(x, t) of eq 11 for x = [beta, gamma, psi, e] on a path of curvature rho [1/m].

    f = [a1*beta + a2*gamma; a3*beta + a4*gamma; gamma - vx*rho (eq 8); vx*(psi + beta)
    (eq 10)]. Units of x_dot: [rad/s, rad/s^2, rad/s, m/s].
    """
    beta, gamma, psi, _ = x
    return np.array([c.a1 * beta + c.a2 * gamma,
                     c.a3 * beta + c.a4 * gamma,
                     gamma - c.vx * rho,
                     c.vx * (psi + beta)])


def A(c: Coefficients) -> FloatArray:
    """
    Jacobian df/dx of eq 11 (f is affine in x): [a1 a2 0 0; a3 a4 0 0; 0 1 0 0; vx 0 vx 0].

    f(x, rho) = A*x + E*rho with E = [0, 0, -vx, 0]' (:func:`E`); docs/equations.md 1.5 issue B.
    """
    return np.array([[c.a1, c.a2, 0.0, 0.0],
                     [c.a3, c.a4, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [c.vx, 0.0, c.vx, 0.0]])


def E(c: Coefficients) -> FloatArray:
    """Curvature column of f = A*x + E*rho: E = [0, 0, -vx, 0]' (eq 8), shape (4,)."""
    return np.array([0.0, 0.0, -c.vx, 0.0])


def B(c: Coefficients) -> FloatArray:
    """Input matrix of eq 11, u = [delta_f, DeltaMz]: [b1 0; b2 b3; 0 0; 0 0], shape (4, 2)."""
    return np.array([[c.b1, 0.0],
                     [c.b2, c.b3],
                     [0.0, 0.0],
                     [0.0, 0.0]])


def B_rear(c: Coefficients) -> FloatArray:
    """
    Rear-steer input column [b4, b5, 0, 0]' of the 4WS extension (docs/equations.md 4.3 item 1).

    Multiplies the measured rear road-wheel angle d_r [rad] (ISO, left positive), a known
    input: x_dot = f + B*u + B_rear*d_r + g. b4 = Cr/(m*vx) [1/s], b5 = -Cr*lr/Iz [1/s^2]
    (factor 1: Cr is the axle stiffness). Shape (4,).
    """
    return np.array([c.b4, c.b5, 0.0, 0.0])


def B1(c: Coefficients) -> FloatArray:
    """Input matrix of the x1 = [beta, gamma] subsystem, eq 17: [b1 0; b2 b3] (2x2)."""
    return np.array([[c.b1, 0.0],
                     [c.b2, c.b3]])


def B1_inv(c: Coefficients) -> FloatArray:
    """
    Inverse of B1 (eq 17, used by eqs 19, 20): [1/b1 0; -b2/(b1*b3) 1/b3].

    det(B1) = b1*b3 > 0 for vx > 0, so B1 is always invertible (docs/equations.md 1.7).
    """
    return np.array([[1.0 / c.b1, 0.0],
                     [-c.b2 / (c.b1 * c.b3), 1.0 / c.b3]])


__all__ = ['A', 'B', 'B1', 'B1_inv', 'B_rear', 'C', 'Coefficients', 'DesignParams', 'E', 'OUTPUT_NAMES',
           'STATE_NAMES', 'V_MIN', 'coefficients', 'f']
