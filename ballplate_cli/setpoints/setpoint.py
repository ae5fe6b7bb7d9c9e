"""Setpoints (thesis Section 3 intro, (3.1)-(3.3), (3.47)-(3.50)) as exact exponential sums.

Every setpoint signal here is a finite sum f(t) = Re sum_k c_k exp(s_k t) with complex c_k, s_k.
That one representation covers the rose curve (pure imaginary s_k), a step (s = 0), exponential
smoothing (3.3) (s_k shifted by -1/tau) and, crucially, the feed-forward controller's angular
setpoint: the particular solution of the linear ODE (3.49) forced by an exponential sum is
obtained by evaluating the ODE's transfer function at each complex frequency s_k (never by
integrating the unstable ODE). Derivatives are exact: d/dt multiplies c_k by s_k.

Per axis the setpoint vector has six components, in this order (``COMPONENTS``):
position, velocity, acceleration, angle, angle rate, feed-forward torque T_hat.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ballplate_cli.setpoints.compiled import evaluate, pack_pair, pack_setpoint

COMPONENTS = ("pos", "vel", "acc", "ang", "ang_rate", "torque_ff")
SMOOTHING_MODES = ("componentwise", "consistent", "none")


@dataclass(frozen=True)
class ExpSum:
    """A real signal f(t) = Re sum_k c_k exp(s_k t).

    Parameters
    ----------
    c : complex ndarray
        Amplitudes (units of the signal).
    s : complex ndarray
        Complex frequencies [1/s].
    """

    c: np.ndarray
    s: np.ndarray

    @staticmethod
    def zero() -> "ExpSum":
        return ExpSum(np.zeros(0, complex), np.zeros(0, complex))

    @staticmethod
    def constant(value: float) -> "ExpSum":
        return ExpSum(np.array([complex(value)]), np.array([0j]))

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.c.size == 0:
            return np.zeros_like(t)
        return np.real(np.exp(np.multiply.outer(t, self.s)) @ self.c)

    def derivative(self, order: int = 1) -> "ExpSum":
        return ExpSum(self.c * self.s**order, self.s)

    def __add__(self, other: "ExpSum") -> "ExpSum":
        return ExpSum(np.concatenate([self.c, other.c]), np.concatenate([self.s, other.s]))

    def scale(self, k: complex) -> "ExpSum":
        return ExpSum(self.c * k, self.s)

    def times_exp(self, sigma: float) -> "ExpSum":
        """Multiply the signal by exp(sigma t)."""
        return ExpSum(self.c, self.s + sigma)

    def filtered(self, H) -> "ExpSum":
        """Steady-state (particular) response of a linear filter with transfer function H(s)."""
        return ExpSum(self.c * np.array([H(s) for s in self.s], dtype=complex), self.s)


# ----------------------------------------------------------------------------------------------
# Rose curve (ERRATA item 1)
# ----------------------------------------------------------------------------------------------

def rose_closing_angle(n: int, d: int) -> float:
    """Angle theta over which the rose r cos(k theta), k = n/d, closes [rad].

    With n/d in lowest terms: pi*d when n*d is odd, 2*pi*d otherwise (ERRATA item 1: 2 pi for the
    quadrifolium, 4 pi for the Duerer folium, pi for the trifolium and circle, 3 pi for the
    limacon trisectrix).
    """
    if n <= 0 or d <= 0:
        raise ValueError("rose n and d must be positive integers")
    gcd = math.gcd(int(n), int(d))
    n, d = n // gcd, d // gcd
    return math.pi * d if (n * d) % 2 == 1 else 2 * math.pi * d


def rose_curve(n: int, d: int, r: float, period: float) -> tuple[ExpSum, ExpSum]:
    """The rose curve x(t), y(t) of ERRATA item 1 (corrected (3.1)-(3.2)).

    x = r/2 [cos((k+1) w t) + cos((k-1) w t)], y = r/2 [sin((k+1) w t) - sin((k-1) w t)],
    k = n/d, w = closing angle / period.

    Parameters
    ----------
    n, d : int
        Rose parameters (quadrifolium n=2, d=1).
    r : float
        Radius [m]: the largest distance of the curve from the origin.
    period : float
        T_r [s], the time to trace the whole closed curve once.
    """
    if r <= 0 or period <= 0:
        raise ValueError("rose r and period must be > 0")
    k = n / d
    w = rose_closing_angle(n, d) / period
    s = np.array([1j * (k + 1) * w, 1j * (k - 1) * w])
    # cos(a t) = Re e^{j a t};  sin(a t) = Re(-j e^{j a t})
    x = ExpSum(np.array([r / 2, r / 2], dtype=complex), s)
    y = ExpSum(np.array([-1j * r / 2, 1j * r / 2], dtype=complex), s)
    return x, y


def step_setpoint(x: float, y: float) -> tuple[ExpSum, ExpSum]:
    """Constant setpoint (x_s, y_s) [m] (Figs 3.6, 3.22, 3.27)."""
    return ExpSum.constant(x), ExpSum.constant(y)


def regulation_setpoint() -> tuple[ExpSum, ExpSum]:
    """Regulation to the origin (Figs 3.5, 3.20, 3.26)."""
    return ExpSum.zero(), ExpSum.zero()


# ----------------------------------------------------------------------------------------------
# Dynamically consistent angular setpoint and feed-forward torque, (3.47)-(3.50)
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AxisFilters:
    """Transfer functions from the position setpoint to the consistent angle and torque.

    Built from one axis's linear model (rows two and four of (1.23)/(1.24)):
    p_dd = a21 p + a23 th + b2 T,  th_dd = a41 p + a43 th + b4 T. Eliminating T gives
    p_dd - kappa th_dd = alpha p + gamma0 th, kappa = b2/b4 (the ODE (3.49), with
    alpha = a21 - kappa a41 and gamma0 = a23 - kappa a43), so the particular solution is
    Theta(s) = (s^2 - alpha) / (gamma0 + kappa s^2) P(s); T_hat = (p_dd - a21 p - a23 th)/b2,
    (3.47) with ERRATA item 2's sign.
    """

    a21: float
    a23: float
    a41: float
    a43: float
    b2: float
    b4: float

    @classmethod
    def from_axis(cls, A: np.ndarray, B: np.ndarray) -> "AxisFilters":
        return cls(float(A[1, 0]), float(A[1, 2]), float(A[3, 0]), float(A[3, 2]), float(B[1]), float(B[3]))

    @property
    def kappa(self) -> float:
        return self.b2 / self.b4

    @property
    def alpha(self) -> float:
        return self.a21 - self.kappa * self.a41

    @property
    def gamma0(self) -> float:
        return self.a23 - self.kappa * self.a43

    def homogeneous_roots(self) -> tuple[float, float]:
        """Roots of (3.49)'s homogeneous part, +-sqrt(-gamma0/kappa) [1/s] (about +-8.69)."""
        r = math.sqrt(-self.gamma0 / self.kappa)
        return -r, r

    def angle_tf(self, s: complex) -> complex:
        den = self.gamma0 + self.kappa * s * s
        if abs(den) < 1e-9 * max(1.0, abs(self.gamma0)):
            raise ValueError(f"setpoint frequency {s} resonates with the homogeneous roots of (3.49)")
        return (s * s - self.alpha) / den

    def angle(self, pos: ExpSum) -> ExpSum:
        return pos.filtered(self.angle_tf)

    def torque(self, pos: ExpSum, ang: ExpSum) -> ExpSum:
        """T_hat = (p_dd - a21 p - a23 th)/b2 as an exponential sum (same s_k as pos and ang)."""
        acc = pos.derivative(2)
        return (acc + pos.scale(-self.a21) + ang.scale(-self.a23)).scale(1.0 / self.b2)


def _smooth(raw: ExpSum, initial: float, tau: float) -> ExpSum:
    """(3.3): raw(t) (1 - e^{-t/tau}) + initial e^{-t/tau}.

    The terms of ``raw``, then those of ``-raw`` at ``s - 1/tau``, then ``initial`` at
    ``-1/tau``: ``raw + raw.scale(-1.0).times_exp(-1/tau) + ExpSum.constant(initial)
    .times_exp(-1/tau)``, the same operations on the same numbers written into two arrays
    (a setpoint smooths twelve components; this is most of building it).
    """
    sigma = -1.0 / tau
    n = raw.c.size
    c = np.empty(2 * n + 1, dtype=complex)
    c[:n] = raw.c
    np.multiply(raw.c, -1.0, out=c[n:2 * n])
    c[2 * n] = initial
    s = np.empty(2 * n + 1, dtype=complex)
    s[:n] = raw.s
    np.add(raw.s, sigma, out=s[n:2 * n])
    s[2 * n] = sigma
    return ExpSum(c, s)


def axis_setpoint(pos_raw: ExpSum, filters: AxisFilters, mode: str, tau: float,
                  initial: tuple[float, float, float, float]) -> list[ExpSum]:
    """The six setpoint components of one axis (``COMPONENTS``) as exponential sums.

    Parameters
    ----------
    pos_raw : ExpSum
        Desired (un-smoothed) position [m].
    filters : AxisFilters
        The axis's linear-model filters (angle and feed-forward torque).
    mode : {"componentwise", "consistent", "none"}
        ``componentwise`` (what the thesis's Simulink model appears to do, and what reproduces its
        figures; ERRATA clarification): each component of the raw setpoint vector is smoothed by
        (3.3) from its own initial value - position, velocity, angle and angle rate from the
        initial state, acceleration and torque from zero. The smoothed vector does *not* obey the
        linear dynamics during the transient. ``consistent``: the position is smoothed by (3.3)
        and every other component is derived from the smoothed signal (its exact derivatives,
        the particular solution of (3.49) for the smoothed forcing, and (3.47)), so the whole
        vector obeys the linear dynamics at every instant. ``none``: no smoothing.
    tau : float
        Smoothing time constant [s].
    initial : (pos0, vel0, ang0, ang_rate0)
        Initial state of the axis.
    """
    p0, v0, a0, w0 = initial
    if mode == "none" or (mode != "consistent" and tau <= 0):
        pos = pos_raw
        ang = filters.angle(pos)
        return [pos, pos.derivative(1), pos.derivative(2), ang, ang.derivative(1), filters.torque(pos, ang)]
    if tau <= 0:
        raise ValueError("smoothing time constant tau must be > 0")
    if mode == "consistent":
        pos = _smooth(pos_raw, p0, tau)
        ang = filters.angle(pos)
        return [pos, pos.derivative(1), pos.derivative(2), ang, ang.derivative(1), filters.torque(pos, ang)]
    if mode == "componentwise":
        ang_raw = filters.angle(pos_raw)
        raw = [pos_raw, pos_raw.derivative(1), pos_raw.derivative(2), ang_raw, ang_raw.derivative(1),
               filters.torque(pos_raw, ang_raw)]
        inits = [p0, v0, 0.0, a0, w0, 0.0]
        return [_smooth(r, i, tau) for r, i in zip(raw, inits)]
    raise ValueError(f"unknown smoothing mode {mode!r}; allowed: {', '.join(SMOOTHING_MODES)}")


@dataclass(frozen=True)
class Setpoint:
    """Both axes' setpoint vectors plus the raw desired curve.

    ``axes[i][j]`` is axis i (0: x-beta, 1: y-gamma), component j of ``COMPONENTS``.
    """

    axes: tuple[list[ExpSum], list[ExpSum]]
    desired: tuple[ExpSum, ExpSum]

    def table(self, t: np.ndarray) -> np.ndarray:
        """Evaluate every component at times ``t``: array (len(t), 2, 6)."""


        return evaluate(self.packed, t)

    @functools.cached_property
    def packed(self) -> np.ndarray:
        """The 12 components packed for the compiled evaluator (:mod:`.compiled`)."""


        return pack_setpoint(*self.coefficients())

    @functools.cached_property
    def packed_desired(self) -> np.ndarray:
        """The desired (x, y) packed as components 0 and 6 (:func:`.compiled.pack_pair`)."""


        return pack_pair(*self.desired)

    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """All 12 components as one exponential sum: (s_k, coef[k, 12]), distinct s_k merged.

        The components share a few complex frequencies, so exp(s t) is evaluated once per
        distinct s (here by :meth:`table`, and inside the compiled adaptive kernel).
        """
        comps = [self.axes[i][j] for i in range(2) for j in range(len(COMPONENTS))]
        s_all = np.concatenate([c.s for c in comps]).astype(complex)
        _, first, inverse = np.unique(np.round(s_all, 12), return_index=True, return_inverse=True)
        s_unique = s_all[first]
        # every term added into its (frequency, component) cell in the order of the terms
        column = np.repeat(np.arange(len(comps)), [c.s.size for c in comps])
        coef = np.zeros(s_unique.size * len(comps), dtype=complex)
        np.add.at(coef, inverse.ravel() * len(comps) + column, np.concatenate([c.c for c in comps]))
        return s_unique, coef.reshape(s_unique.size, len(comps))

    def desired_xy(self, t: np.ndarray) -> np.ndarray:
        """The un-smoothed desired (x, y) [m] at ``t``: array (len(t), 2)."""


        return evaluate(self.packed_desired, t)[:, :, 0].copy()


def build_setpoint(desired: tuple[ExpSum, ExpSum], filters: tuple[AxisFilters, AxisFilters],
                   mode: str, tau: float, x0: np.ndarray) -> Setpoint:
    """Setpoint vectors of both axes from the desired curve and the initial state (1.2) ``x0``."""
    ax1 = axis_setpoint(desired[0], filters[0], mode, tau, (x0[0], x0[1], x0[2], x0[3]))
    ax2 = axis_setpoint(desired[1], filters[1], mode, tau, (x0[4], x0[5], x0[6], x0[7]))
    return Setpoint(axes=(ax1, ax2), desired=desired)
