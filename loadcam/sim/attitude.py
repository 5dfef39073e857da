"""The flight controller's ANGLE-mode attitude response: steps in the angle setpoint (the
roll or pitch stick, as loadcam sends it over MSP) against the attitude that follows.

``loadcam sim --attitude-response [--fc betaflight-sitl[:PATH]]`` flies the same plan of
stick steps on

* the angle-mode model of loadcam's simulator (``--fc sim``, :mod:`loadcam.sim.physics`:
  second order, ``sim.attitude_omega_rad_s`` / ``sim.attitude_damping``, rate limit), stepped
  directly (no link delay), and
* the real firmware (Betaflight SITL, :mod:`loadcam.sim.sitl`) flying the rigid-body QUADX
  in the bridge process (:mod:`loadcam.sim.bridge`) with the vehicle held in place (a test
  stand: the rotation is free, the cable attaches at the centre of mass so the load exerts
  no moment, the translation cannot run away), hover throttle, RC at 100 Hz over the MSP
  link the controller uses; the true attitude comes from the bridge, 500 samples/s.

Each step is measured from the instant the setpoint changed (for the firmware: the
SET_RAW_RC frame written to the socket, so the delay includes the MSP link and the
firmware's RX path): delay (to 10 % of the step), rise 10–90 %, overshoot, 5 % settling,
final value / setpoint, and a least-squares fit of ``K * step2(t - delay; omega, zeta)`` —
the same form as the simulator's model, so its two parameters can be set from the fit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.msp.client import MspClient
from loadcam.msp.messages import RcCommand
from loadcam.sim import physics as ph
from loadcam.sim import sitl as bf
from loadcam.sim.bridge import start_bridge
from loadcam.sim.world import params_from_config

HOLD_S = 1.5  # each setpoint is held this long
AXES = ("roll", "pitch")


@dataclass(frozen=True)
class StepSegment:
    axis: str  # roll | pitch
    angle_deg: float  # setpoint, loadcam convention (roll right +, pitch nose up +)


def default_plan(amplitudes_deg: tuple[float, ...] = (5.0, 10.0)) -> list[StepSegment]:
    """Up and back down on each axis, each amplitude, both signs for the largest."""
    plan: list[StepSegment] = []
    for axis in AXES:
        for a in amplitudes_deg:
            plan += [StepSegment(axis, a), StepSegment(axis, 0.0)]
        plan += [StepSegment(axis, -amplitudes_deg[-1]), StepSegment(axis, 0.0)]
    return plan


def rc_for(seg: StepSegment, max_angle_deg: float) -> tuple[int, int]:
    """Roll and pitch stick µs giving ``seg``'s setpoint in ANGLE mode (full stick =
    ``max_angle_deg``; pitch stick high = nose down)."""
    d = round(500.0 * seg.angle_deg / max_angle_deg)
    if seg.axis == "roll":
        return 1500 + d, 1500
    return 1500, 1500 - d


@dataclass(frozen=True)
class StepFit:
    """One step's figures (s, degrees, fractions); ``None`` where undefined."""

    axis: str
    from_deg: float
    to_deg: float
    delay_s: float | None
    rise_s: float | None
    overshoot: float | None
    settling_s: float | None
    gain: float | None
    fit_delay_s: float
    fit_omega_rad_s: float
    fit_zeta: float
    fit_gain: float
    fit_rms_deg: float


def second_order_step(t: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """Unit step response of ``omega^2 / (s^2 + 2 zeta omega s + omega^2)`` at ``t >= 0``
    (0 before)."""
    t = np.maximum(t, 0.0)
    if zeta < 1.0:
        wd = omega * math.sqrt(1.0 - zeta * zeta)
        phi = math.acos(zeta)
        y = 1.0 - np.exp(-zeta * omega * t) * np.sin(wd * t + phi) / math.sqrt(1.0 - zeta * zeta)
    elif zeta == 1.0:
        y = 1.0 - np.exp(-omega * t) * (1.0 + omega * t)
    else:
        r = math.sqrt(zeta * zeta - 1.0)
        s1, s2 = -omega * (zeta - r), -omega * (zeta + r)
        y = 1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
    return np.asarray(y)


def fit_step(t: np.ndarray, y: np.ndarray, y0: float, y1: float) -> tuple[float, ...]:
    """Least squares of ``y0 + K (y1 - y0) step2(t - delay; omega, zeta)``: a grid of omega
    (2..60 rad/s) and zeta (0.05..2) for each delay, the delay coarse (0..100 ms by 5 ms)
    then fine (1 ms) around the best, K by linear least squares; returns (delay, omega,
    zeta, K, rms in the units of ``y``)."""
    span = y1 - y0
    if abs(span) < 1e-9 or t.size < 4:
        return (0.0, 0.0, 0.0, 0.0, math.inf)
    z = (y - y0) / span
    omegas = np.geomspace(2.0, 60.0, 36)
    zetas = np.geomspace(0.05, 2.0, 28)
    best = (0.0, 0.0, 0.0, 0.0, math.inf)

    def at(delay: float) -> None:
        nonlocal best
        s = _step_grid(np.maximum(t - delay, 0.0), omegas, zetas)  # (omega, zeta, samples)
        den = np.einsum("ijk,ijk->ij", s, s)
        k = np.einsum("ijk,k->ij", s, z) / np.where(den > 0, den, np.inf)
        res = k[..., None] * s - z
        rms = np.sqrt(np.mean(res * res, axis=-1)) * abs(span)
        i, j = np.unravel_index(int(np.argmin(rms)), rms.shape)
        if rms[i, j] < best[4]:
            best = (delay, float(omegas[i]), float(zetas[j]), float(k[i, j]), float(rms[i, j]))

    for delay in np.arange(0.0, 0.1001, 0.005):
        at(round(float(delay), 3))
    centre = best[0]
    for delay in np.arange(max(0.0, centre - 0.004), centre + 0.0041, 0.001):
        at(round(float(delay), 3))
    # then omega and zeta finer around the best, with the delay again
    omegas = best[1] * np.linspace(0.88, 1.12, 13)
    zetas = best[2] * np.linspace(0.85, 1.15, 13)
    centre = best[0]
    for delay in np.arange(max(0.0, centre - 0.003), centre + 0.0031, 0.001):
        at(round(float(delay), 3))
    return best


def _step_grid(t: np.ndarray, omegas: np.ndarray, zetas: np.ndarray) -> np.ndarray:
    """:func:`second_order_step` for every (omega, zeta) at once, through the poles
    ``s1, s2 = omega (-zeta +- sqrt(zeta^2 - 1))`` (complex for zeta < 1; zeta = 1 is
    nudged off the double pole)."""
    w = omegas[:, None, None]
    z = np.where(np.abs(zetas - 1.0) < 1e-6, 1.0 + 1e-6, zetas)[None, :, None]
    r = np.sqrt((z * z - 1.0).astype(complex))
    s1, s2 = w * (-z + r), w * (-z - r)
    tt = t[None, None, :]
    y = 1.0 + (s2 * np.exp(s1 * tt) - s1 * np.exp(s2 * tt)) / (s1 - s2)
    return np.asarray(y.real)


def step_figures(
    t: np.ndarray, y: np.ndarray, axis: str, y0: float, y1: float, *, fit: bool = True
) -> StepFit:
    """The figures of one step from ``y0`` to ``y1`` (degrees), ``t`` from the setpoint
    change (s)."""
    span = y1 - y0
    z = (y - y0) / span if abs(span) > 1e-9 else np.zeros_like(y)

    def first(mask: np.ndarray) -> float | None:
        idx = np.flatnonzero(mask)
        return float(t[idx[0]]) if idx.size else None

    delay = first(z >= 0.1)
    t90 = first(z >= 0.9)
    rise = None if delay is None or t90 is None else t90 - delay
    tail = z[t >= t[-1] - 0.3]
    gain = float(np.mean(tail)) if tail.size else None
    peak = float(np.max(z))
    overshoot = None if gain is None or gain <= 0 else max(0.0, peak / gain - 1.0)
    settling = None
    if gain is not None:
        out = np.flatnonzero(np.abs(z - gain) > 0.05 * max(abs(gain), 1e-9))
        settling = float(t[out[-1]]) if out.size else 0.0
        if out.size and out[-1] == len(t) - 1:
            settling = None
    fd, fw, fz, fk, frms = fit_step(t, y, y0, y1) if fit else (0.0, 0.0, 0.0, 0.0, 0.0)
    return StepFit(axis, y0, y1, delay, rise, overshoot, settling, gain, fd, fw, fz, fk, frms)


def analyse(
    t: np.ndarray, att_deg: dict[str, np.ndarray], changes: list[tuple[float, StepSegment]]
) -> list[StepFit]:
    """Every setpoint change in ``changes`` ((t, segment), t on the same clock as ``t``)
    cut out of the recorded attitude until the next change."""
    fits = []
    prev = {a: 0.0 for a in AXES}
    for i, (t0, seg) in enumerate(changes):
        t1 = changes[i + 1][0] if i + 1 < len(changes) else t[-1]
        sel = (t >= t0) & (t < t1)
        y0 = prev[seg.axis]
        if sel.sum() > 10 and abs(seg.angle_deg - y0) > 0.5:
            ts, ys = _decimate(t[sel] - t0, att_deg[seg.axis][sel], 0.004)
            fits.append(step_figures(ts, ys, seg.axis, y0, seg.angle_deg))
        prev[seg.axis] = seg.angle_deg
    return fits


def _decimate(t: np.ndarray, y: np.ndarray, spacing_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Every k-th sample so that they are about ``spacing_s`` apart (keeps the fit cheap)."""
    if t.size < 3:
        return t, y
    k = max(1, round(spacing_s / max(float(np.median(np.diff(t))), 1e-9)))
    return t[::k], y[::k]


# ---------------------------------------------------------------- the angle-mode model


def run_model(cfg: Any, plan: list[StepSegment], hold_s: float = HOLD_S) -> list[StepFit]:
    """The plan on the simulator's angle-mode model (held in place, hover throttle)."""
    params = params_from_config(cfg)
    dt = 1.0 / cfg.sim.physics_hz
    state = ph.initial_state(params, (0.0, 0.0, -2.0), hovering=True)
    t_list: list[float] = []
    att: dict[str, list[float]] = {a: [] for a in AXES}
    changes: list[tuple[float, StepSegment]] = []
    t = 0.0
    for seg in [StepSegment("roll", 0.0), *plan]:
        roll_us, pitch_us = rc_for(seg, cfg.control.max_angle_deg)
        changes.append((t, seg))
        n = round(hold_s / dt)
        rc = (float(roll_us), float(pitch_us), 1500.0, float(cfg.control.hover_throttle_us))
        for _ in range(n):
            state, _info = ph.step(
                state, ph.Inputs(rc_us=rc, motors_on=True, held=True), params, dt
            )
            t += dt
            t_list.append(t)
            r, p, _y = state.attitude
            att["roll"].append(math.degrees(r))
            att["pitch"].append(math.degrees(p))
    return analyse(np.array(t_list), {a: np.array(v) for a, v in att.items()}, changes[1:])


# ---------------------------------------------------------------- the firmware


def run_firmware(
    cfg: Any, binary: Path, workdir: Path, plan: list[StepSegment], hold_s: float = HOLD_S
) -> tuple[list[StepFit], dict[str, Any]]:
    """The plan on the real firmware (module docstring); the fits and what ran."""
    hover = round(bf.hover_throttle_us(cfg))
    cfg = dataclasses.replace(
        cfg, control=dataclasses.replace(cfg.control, hover_throttle_us=hover)
    )
    c = cfg.control
    aux_off, aux_on = round(c.disarm_us), round(c.arm_us)
    fc = bf.BetaflightSitl(binary, cfg, workdir)
    samples: list[Any] = []
    changes_ns: list[tuple[int, StepSegment]] = []
    info: dict[str, Any] = {}
    try:
        fc.start()
        bridge = start_bridge(fc)
        bridge.go(time.monotonic_ns())
        bridge.set_controls(True, (0.0, 0.0, 0.0), -1)  # on the stand
        with MspClient(f"tcp://127.0.0.1:{bf.MSP_PORT}", timeout_s=0.3, retries=3) as m:
            deadline = time.monotonic() + 40.0
            while True:  # a receiver that talks, switch low, until nothing blocks arming
                m.set_raw_rc(RcCommand(throttle=1000, aux=(aux_off,)))
                names = m.status().arming_disable_names or []
                samples += bridge.states()
                if not names:
                    break
                if time.monotonic() > deadline:
                    raise bf.SitlError(f"the firmware refuses to arm: {', '.join(names)}")
                time.sleep(0.02)
            while not bridge.armed:
                m.set_raw_rc(RcCommand(throttle=1000, aux=(aux_on,)))
                samples += bridge.states()
                if time.monotonic() > deadline:
                    raise bf.SitlError("the firmware did not arm")
                time.sleep(0.01)

            def hold(seg: StepSegment, seconds: float, mark: bool) -> None:
                roll_us, pitch_us = rc_for(seg, c.max_angle_deg)
                rc = RcCommand(roll=roll_us, pitch=pitch_us, throttle=hover, aux=(aux_on,))
                end = time.monotonic() + seconds
                first = True
                while time.monotonic() < end:
                    m.set_raw_rc(rc)
                    if first and mark:
                        changes_ns.append((time.monotonic_ns(), seg))
                    first = False
                    samples.extend(bridge.states())
                    time.sleep(0.01)

            hold(StepSegment("roll", 0.0), 2.0, mark=False)  # spin up, level
            for seg in plan:
                hold(seg, hold_s, mark=True)
            m.set_raw_rc(RcCommand(throttle=1000, aux=(aux_off,)))
        info["bridge"] = bridge.stop()
        info["hover_throttle_us"] = hover
    finally:
        fc.close()
    t_ns = np.array([s.t0_ns + s.state.t_s * 1e9 for s in samples])
    att = {
        "roll": np.degrees([s.state.attitude[0] for s in samples]),
        "pitch": np.degrees([s.state.attitude[1] for s in samples]),
    }
    base = changes_ns[0][0] if changes_ns else 0
    t = (t_ns - base) / 1e9
    changes = [((tn - base) / 1e9, seg) for tn, seg in changes_ns]
    return analyse(t, att, changes), info


def summary(fits: list[StepFit]) -> dict[str, float | None]:
    """Medians over the steps (robust to one disturbed step)."""

    def med(name: str) -> float | None:
        vals = [getattr(f, name) for f in fits if getattr(f, name) is not None]
        return float(np.median(vals)) if vals else None

    return {
        "steps": len(fits),
        "delay_s": med("delay_s"),
        "rise_s": med("rise_s"),
        "overshoot": med("overshoot"),
        "settling_s": med("settling_s"),
        "gain": med("gain"),
        "fit_delay_s": med("fit_delay_s"),
        "fit_omega_rad_s": med("fit_omega_rad_s"),
        "fit_zeta": med("fit_zeta"),
        "fit_gain": med("fit_gain"),
        "fit_rms_deg": med("fit_rms_deg"),
    }


def table(rows: dict[str, list[StepFit]]) -> str:
    """A plain-text table: one line per step, then the medians, per flight controller."""

    def f(v: float | None, scale: float = 1.0, nd: int = 0, unit: str = "") -> str:
        return "-" if v is None else f"{v * scale:.{nd}f}{unit}"

    head = (
        f"{'fc':<16} {'axis':<5} {'step':>11} {'delay':>7} {'rise':>7} {'over':>6} "
        f"{'settle':>7} {'gain':>5} | fit: {'delay':>6} {'omega':>6} {'zeta':>5} {'K':>5} {'rms':>5}"
    )
    lines = [head]
    for name, fits in rows.items():
        for s in fits:
            lines.append(
                f"{name:<16} {s.axis:<5} {s.from_deg:+5.1f}>{s.to_deg:+5.1f} "
                f"{f(s.delay_s, 1000, 0, 'ms'):>7} {f(s.rise_s, 1000, 0, 'ms'):>7} "
                f"{f(s.overshoot, 100, 0, '%'):>6} {f(s.settling_s, 1000, 0, 'ms'):>7} "
                f"{f(s.gain, 1, 2):>5} | {f(s.fit_delay_s, 1000, 0, 'ms'):>11} "
                f"{s.fit_omega_rad_s:6.1f} {s.fit_zeta:5.2f} {s.fit_gain:5.2f} {s.fit_rms_deg:5.2f}"
            )
        m = summary(fits)
        lines.append(
            f"{name:<16} {'median':<17} {f(m['delay_s'], 1000, 0, 'ms'):>7} "
            f"{f(m['rise_s'], 1000, 0, 'ms'):>7} {f(m['overshoot'], 100, 0, '%'):>6} "
            f"{f(m['settling_s'], 1000, 0, 'ms'):>7} {f(m['gain'], 1, 2):>5} | "
            f"{f(m['fit_delay_s'], 1000, 0, 'ms'):>11} {f(m['fit_omega_rad_s'], 1, 1):>6} "
            f"{f(m['fit_zeta'], 1, 2):>5} {f(m['fit_gain'], 1, 2):>5} {f(m['fit_rms_deg'], 1, 2):>5}"
        )
    return "\n".join(lines)
