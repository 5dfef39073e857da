"""The horizontal loop as a linear model: vehicle + pendulum + the FC's attitude response
(with its delay) + the position PD + the accel swing law with its prediction lead. One axis,
small angles, SI units, the commanded acceleration ``u`` (``g tan tilt``) as the loop's
break point.

States ``[x, v, vf, theta, theta', a, a', delay...]``:

* ``v' = (1 + mu) a + mu g theta`` — the thrust holds vehicle and load, so its tilt ``a``
  accelerates the vehicle ``1 + mu`` times; the cable pulls it towards the load;
* ``theta'' = -(g/L) theta - v'/L`` — the load's pendulum, driven by the attachment point;
* ``a'' = w_a^2 (k_a u(t - tau) - a) - 2 z_a w_a a'`` — the FC's angle mode (a second-order
  response with a delay: the firmware's identified one, or the simulator's model), the
  delay as a Padé approximant;
* ``vf' = (v - vf) / d_filter_s`` — the position loop's filtered rate;
* ``u = -kp x - kd vf + k_angle th + k_rate th'`` with ``(th, th')`` the swing the filter
  predicts ``lead_s`` ahead, the measured acceleration ``a`` held (:func:`swing.predict`).

The camera latency is not a state: the filter fuses each image at its capture time and
predicts to now through the logged accelerations, so on a noise-free linear model its
estimate is exact (the separation principle); the latency's cost is noise and model error,
which the simulator's sweeps measure (docs/control.md).

:func:`place_pendulum` places the swing gains on this model: the pendulum pair at its own
frequency with the requested damping, the attitude response and its delay included (the
closed form in :func:`loadcam.control.swing.accel_gains` is the same with an ideal attitude
loop). :func:`margins` reports what a design keeps: the least damped mode, and how much
extra loop gain and extra delay it takes before a mode goes unstable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from loadcam.control.laws import G

PADE_ORDER = 3


@dataclass(frozen=True)
class AttitudeModel:
    """The FC's angle-mode response: commanded tilt -> tilt. ``omega_rad_s`` 0 = ideal."""

    omega_rad_s: float = 0.0
    damping: float = 0.9
    delay_s: float = 0.0
    gain: float = 1.0

    @property
    def ideal(self) -> bool:
        return self.omega_rad_s <= 0.0 and self.delay_s <= 0.0


@dataclass(frozen=True)
class Loop:
    length_m: float  # the true cable
    mu: float  # load / vehicle mass
    kp: float
    kd: float
    d_filter_s: float
    k_angle: float
    k_rate: float
    lead_s: float
    attitude: AttitudeModel
    model_length_m: float | None = None  # the cable the filter's prediction assumes


def _pade(delay_s: float, order: int = PADE_ORDER) -> tuple[np.ndarray, ...]:
    """State space (A, B, C, D) of the [order/order] Padé approximant of exp(-delay s)."""
    if delay_s <= 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    n = order
    # coefficients of exp(-sT) ~ N(-s)/N(s), N(s) = sum c_k (sT)^k
    c = [
        math.factorial(2 * n - k)
        * math.factorial(n)
        / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
        for k in range(n + 1)
    ]
    den = np.array([c[k] * delay_s**k for k in range(n, -1, -1)])  # highest power first
    num = np.array([c[k] * (-delay_s) ** k for k in range(n, -1, -1)])
    den, num = den / den[0], num / den[0]
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    d = num[0]
    cc = (num[1:] - d * den[1:]).reshape(1, n)
    return a, b, cc, np.array([[d]])


def _predict_matrix(model_length_m: float, mu: float, lead_s: float) -> np.ndarray:
    """Rows giving (theta, theta') predicted ``lead_s`` ahead from (theta, theta', a):
    the filter's pendulum ``theta'' = -(g/L') theta - a/L'``, ``L' = L/(1 + mu)``, a held."""
    lp = model_length_m / (1.0 + mu)
    w = math.sqrt(G / lp)
    c, s = math.cos(w * lead_s), math.sin(w * lead_s)
    # constant input b = -a/L': theta_p = b/w^2
    return np.array(
        [
            [c, s / w, -(1.0 - c) / (w * w * lp)],
            [-w * s, c, -s / (w * lp)],
        ]
    )


def _plant(loop: Loop, extra_delay_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """(A, B, n_core) of the open loop from the commanded acceleration u. Core states:
    x, v, vf, theta, theta', a, a' (ideal attitude: a follows u through the delay only)."""
    L, mu = loop.length_m, loop.mu
    att = loop.attitude
    pa, pb, pc, pd = _pade(att.delay_s + extra_delay_s)
    nd = pa.shape[0]
    n = 7 + nd
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    X, V, VF, TH, THD, AA, AD = range(7)
    # v' = (1 + mu) a + mu g theta ; theta'' = -(g/L) theta - v'/L
    A[X, V] = 1.0
    A[V, AA] = 1.0 + mu
    A[V, TH] = mu * G
    A[TH, THD] = 1.0
    A[THD, TH] = -G / L - mu * G / L
    A[THD, AA] = -(1.0 + mu) / L
    tf = max(loop.d_filter_s, 1e-4)
    A[VF, V] = 1.0 / tf
    A[VF, VF] = -1.0 / tf
    # the delayed command u_d = pc z + pd u, z' = pa z + pb u
    if nd:
        A[7:, 7:] = pa
        B[7:, 0] = pb[:, 0]
    if att.omega_rad_s > 0:
        w, z = att.omega_rad_s, att.damping
        A[AA, AD] = 1.0
        A[AD, AA] = -w * w
        A[AD, AD] = -2.0 * z * w
        if nd:
            A[AD, 7:] += w * w * att.gain * pc[0]
        B[AD, 0] += w * w * att.gain * pd[0, 0]
    else:
        # a = k u_d: an algebraic state; model it as a very fast first-order lag
        fast = 1000.0
        A[AA, AA] = -fast
        if nd:
            A[AA, 7:] += fast * att.gain * pc[0]
        B[AA, 0] += fast * att.gain * pd[0, 0]
        A[AD, AD] = -fast  # unused
    return A, B, n


def _feedback(loop: Loop, n: int) -> np.ndarray:
    """The row K with u = K x (position PD + the predicted swing feedback)."""
    K = np.zeros((1, n))
    K[0, 0] = -loop.kp
    K[0, 2] = -loop.kd
    model_l = loop.model_length_m or loop.length_m
    m = _predict_matrix(model_l, loop.mu, loop.lead_s)
    sw = np.array([loop.k_angle, loop.k_rate]) @ m  # on (theta, theta', a)
    K[0, 3] += sw[0]
    K[0, 4] += sw[1]
    K[0, 5] += sw[2]
    return K


def closed_loop(loop: Loop, gain: float = 1.0, extra_delay_s: float = 0.0) -> np.ndarray:
    """The closed loop's eigenvalues (the loop gain scaled by ``gain``, ``extra_delay_s``
    more delay in the attitude path)."""
    A, B, n = _plant(loop, extra_delay_s)
    K = _feedback(loop, n)
    return np.linalg.eigvals(A + gain * (B @ K))


@dataclass(frozen=True)
class Mode:
    omega_rad_s: float  # natural frequency |s|
    damping: float  # -Re(s)/|s|


@dataclass(frozen=True)
class Margins:
    modes: tuple[Mode, ...]  # slow modes (|s| < 60 rad/s), least damped first
    least_damping: float
    gain_margin: float  # the loop gain may grow this many times before instability
    gain_margin_low: float  # ... or shrink to this fraction
    delay_margin_s: float  # extra delay in the attitude path before instability
    stable: bool


SLOW = 60.0  # rad/s: modes above this are the Padé/filter artefacts, not flight modes


def _stable(eig: np.ndarray) -> bool:
    return bool(np.all(eig.real < -1e-9))


def _modes(eig: np.ndarray) -> tuple[Mode, ...]:
    out = []
    for s in eig:
        if s.imag < -1e-9:
            continue  # one of each conjugate pair
        w = abs(s)
        if w < 1e-6 or w > SLOW:
            continue
        out.append(Mode(float(w), float(-s.real / w)))
    return tuple(sorted(out, key=lambda m: m.damping))


def _bisect(ok_at, lo: float, hi: float, iters: int = 40) -> float:
    """The boundary between ok_at(lo) True and ok_at(hi) False."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if ok_at(mid):
            lo = mid
        else:
            hi = mid
    return lo


def margins(loop: Loop) -> Margins:
    """The least damped mode, and the loop-gain and delay margins (by scanning)."""
    eig = closed_loop(loop)
    stable = _stable(eig)
    modes = _modes(eig)
    least = modes[0].damping if modes else 1.0
    if not stable:
        return Margins(modes, least, 0.0, 0.0, 0.0, False)
    gm_hi = 100.0
    if not _stable(closed_loop(loop, gain=gm_hi)):
        gm_hi = _bisect(lambda k: _stable(closed_loop(loop, gain=k)), 1.0, gm_hi)
    gm_lo = 0.0
    if not _stable(closed_loop(loop, gain=1e-3)):
        gm_lo = 1.0 - _bisect(lambda k: _stable(closed_loop(loop, gain=1.0 - k)), 0.0, 1.0)
    dm = 1.0
    if not _stable(closed_loop(loop, extra_delay_s=dm)):
        dm = _bisect(lambda d: _stable(closed_loop(loop, extra_delay_s=d)), 0.0, dm)
    return Margins(modes, least, gm_hi, gm_lo, dm, True)


def place_pendulum(
    length_m: float,
    mu: float,
    kp: float,
    kd: float,
    d_filter_s: float,
    zeta: float,
    attitude: AttitudeModel,
    lead_s: float = 0.0,
) -> tuple[float, float]:
    """(k_angle, k_rate) that put a closed-loop pole pair at the pendulum's own frequency
    ``w' = sqrt((1 + mu) g / L)`` with damping ``zeta``, on the model with the attitude
    response and its exact delay: ``1 = K G(s*) exp(-tau s*)`` at the pole ``s*`` is one
    complex equation, affine in the two swing gains."""
    wp = math.sqrt((1.0 + mu) * G / length_m)
    s = complex(-zeta * wp, wp * math.sqrt(max(1.0 - zeta * zeta, 0.0)))
    base = Loop(
        length_m,
        mu,
        kp,
        kd,
        d_filter_s,
        0.0,
        0.0,
        lead_s,
        AttitudeModel(attitude.omega_rad_s, attitude.damping, 0.0, attitude.gain),
    )
    A, B, n = _plant(base)
    gs = np.linalg.solve(s * np.eye(n) - A, B[:, 0]) * np.exp(-attitude.delay_s * s)
    k_pos = _feedback(base, n)[0]  # the PD part (swing gains zero)
    m = _predict_matrix(length_m, mu, lead_s)
    sw = m @ gs[3:6]  # (theta_hat, theta_hat') per unit u at s*
    rhs = 1.0 - complex(k_pos @ gs)
    # k_angle * sw[0] + k_rate * sw[1] = rhs  (real and imaginary parts)
    mat = np.array([[sw[0].real, sw[1].real], [sw[0].imag, sw[1].imag]])
    ka, kr = np.linalg.solve(mat, np.array([rhs.real, rhs.imag]))
    return float(ka), float(kr)
