"""Reference trajectories (thesis §4.3.3): pure functions of time since the start.

Each returns a :class:`~loadcam.control.laws.Target` in NED (m, m/s, m/s^2): the position
and the velocity and acceleration feed-forward of eq 4.13. Kinds:

* ``hover``: ``center``.
* ``step``: ``center + size`` north for the first half of each period, then ``center``
  (``period_s = 0``: one step, held). The thesis' aggressive step (§7.5.1) is one step.
* ``point``: a minimum-jerk move from ``start`` to ``center`` in ``period_s`` (a quintic:
  zero velocity and acceleration at both ends).
* ``circle`` (eq 4.23): ``center + size (cos wt, sin wt, 0)``, ``w = 2 pi / period_s``.
* ``figure8`` (eq 4.24, lemniscate of Bernoulli, a = b = size):
  ``x = size sqrt2 cos t / (sin^2 t + 1)``, ``y = size sqrt2 cos t sin t / (sin^2 t + 1)``,
  ``t = w * time``; the north extent is ``±size sqrt2``.

:func:`with_lead_in` prefixes any of them with a minimum-jerk move from where the vehicle
is to the trajectory's first point, so entering a trajectory never steps the setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from loadcam.control.laws import Target, Vec3
from loadcam.schema import TrajectoryKind

KINDS = tuple(TrajectoryKind)


@dataclass(frozen=True)
class TrajectorySpec:
    kind: str
    center: Vec3
    size_m: float = 0.0
    period_s: float = 0.0
    yaw: float = 0.0
    start: Vec3 = (0.0, 0.0, 0.0)  # ``point`` only
    swing_free: bool = True

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(
                f"trajectory kind must be one of {', '.join(KINDS)}, got {self.kind!r}"
            )
        vals = (*self.center, *self.start, self.size_m, self.period_s, self.yaw)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            raise ValueError(f"trajectory numbers must be finite, got {self!r}")
        if self.size_m < 0:
            raise ValueError(f"trajectory size_m must be >= 0, got {self.size_m}")
        if self.kind in ("circle", "figure8", "point") and self.period_s <= 0:
            raise ValueError(f"{self.kind} needs period_s > 0, got {self.period_s}")
        if self.period_s < 0:
            raise ValueError(f"trajectory period_s must be >= 0, got {self.period_s}")


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _min_jerk(a: Vec3, b: Vec3, duration: float, t: float) -> tuple[Vec3, Vec3, Vec3]:
    if duration <= 0 or t >= duration:
        return b, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if t <= 0:
        return a, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    s = t / duration
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    return (
        (a[0] + p * d[0], a[1] + p * d[1], a[2] + p * d[2]),
        (dp * d[0], dp * d[1], dp * d[2]),
        (ddp * d[0], ddp * d[1], ddp * d[2]),
    )


def _lemniscate(size: float, u: float) -> tuple[float, float]:
    den = math.sin(u) ** 2 + 1.0
    return (
        size * math.sqrt(2.0) * math.cos(u) / den,
        size * math.sqrt(2.0) * math.cos(u) * math.sin(u) / den,
    )


def sample(spec: TrajectorySpec, t: float) -> Target:
    """The target at ``t`` seconds after the trajectory started (t < 0 gives t = 0)."""
    t = max(t, 0.0)
    zero: Vec3 = (0.0, 0.0, 0.0)
    if spec.kind == "hover":
        return Target(spec.center, spec.yaw)
    if spec.kind == "step":
        on = spec.period_s <= 0 or (t % spec.period_s) < spec.period_s / 2.0
        pos = _add(spec.center, (spec.size_m, 0.0, 0.0)) if on else spec.center
        return Target(pos, spec.yaw, zero, zero)
    if spec.kind == "point":
        p, v, a = _min_jerk(spec.start, spec.center, spec.period_s, t)
        return Target(p, spec.yaw, v, a)
    w = 2.0 * math.pi / spec.period_s
    r = spec.size_m
    if spec.kind == "circle":
        c, s = math.cos(w * t), math.sin(w * t)
        pos = _add(spec.center, (r * c, r * s, 0.0))
        return Target(
            pos, spec.yaw, (-r * w * s, r * w * c, 0.0), (-r * w * w * c, -r * w * w * s, 0.0)
        )
    # figure8: derivatives by central differences of the closed form (smooth, exact enough)
    h = 1e-4
    x0, y0 = _lemniscate(r, w * t)
    xp, yp = _lemniscate(r, w * (t + h))
    xm, ym = _lemniscate(r, w * (t - h))
    vel = ((xp - xm) / (2 * h), (yp - ym) / (2 * h), 0.0)
    acc = ((xp - 2 * x0 + xm) / h**2, (yp - 2 * y0 + ym) / h**2, 0.0)
    return Target(_add(spec.center, (x0, y0, 0.0)), spec.yaw, vel, acc)


def with_lead_in(spec: TrajectorySpec, start: Vec3, lead_in_s: float, t: float) -> Target:
    """``spec`` preceded by a minimum-jerk move of ``lead_in_s`` from ``start`` to its first
    point; ``t`` counts from the start of the lead-in."""
    if t >= lead_in_s:
        return sample(spec, t - lead_in_s)
    first = sample(spec, 0.0)
    p, v, a = _min_jerk(start, first.pos, lead_in_s, t)
    return Target(p, spec.yaw, v, a)


def vertical_ramp(
    current_d: float,
    goal_d: float,
    max_climb_m_s: float,
    max_descent_m_s: float,
    dt: float,
    accel_m_s2: float = 1.0,
) -> tuple[float, float | None]:
    """Move a height reference (NED d, up is negative) towards ``goal_d`` at no more than
    the climb/descent rate (0 = unlimited), slowing down as it arrives (``v <= sqrt(2 a
    distance)``) so the vehicle is not asked to stop dead. Returns the new reference and
    its velocity, or ``(goal_d, None)`` once there (keep the goal's own feed-forward)."""
    remaining = goal_d - current_d
    vmax = max_climb_m_s if remaining < 0 else max_descent_m_s
    if vmax <= 0 or abs(remaining) <= 1e-4:
        return goal_d, None
    speed = min(vmax, math.sqrt(2.0 * accel_m_s2 * abs(remaining)))
    if speed * dt >= abs(remaining):
        return goal_d, None
    moved = math.copysign(speed * dt, remaining)
    return current_d + moved, moved / dt
