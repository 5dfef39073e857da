"""Which swing estimate the controller uses: vision when it has one, otherwise the best
camera-free estimate whose predicted error is under ``estimate.max_error_rad``, otherwise
none (the swing term off, as without this package).

:func:`select` is the one hook the controller calls each step (pure: state in, state out).
Every step it

* builds the on-board inputs (:mod:`loadcam.estimate.features`) and steps the echo state
  network's reservoir, so the network is warmed up whenever vision goes (it is not used
  before ``WARMUP_STEPS``), and its angles through a pendulum Kalman filter that gives
  their rates (:func:`loadcam.estimate.pendulum.kf_step`);
* while vision is valid (the filter's estimate from a fresh measurement, not its bridge):
  anchors the physics predictor at the vision state and refines the network's readout by
  recursive least squares towards it (``estimate.online``), keeping a running RMS of the
  network's error *before* each update (its on-line predicted error);
* without vision: carries the physics predictor on with the measured acceleration and
  takes whichever of the two has the smaller predicted error, if that is under the bound.
  The network's predicted error is its validation RMS, or after ``ONLINE_MIN_S`` of
  vision the larger of that and its on-line RMS, and infinite while its inputs lie outside
  the training range (it would extrapolate);
  the predictor's grows with the time since its anchor (:mod:`loadcam.estimate.pendulum`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from loadcam.estimate import esn, pendulum
from loadcam.estimate import features as ft
from loadcam.estimate.model import ModelError, SwingModel, Vehicle, load

SOURCES = ("vision", "model", "none")
DEFAULT_PHYSICS_RATE = 0.05  # rad/s, when neither the config nor a model says
ONLINE_RMS_TAU_S = 30.0  # time constant of the on-line error's running mean
ONLINE_MIN_S = 10.0  # vision-valid time before the on-line RMS is trusted over validation
WARMUP_STEPS = 200  # reservoir steps before the network is used (its start is forgotten)


@dataclass(frozen=True, eq=False)
class EstimateParams:
    max_error_rad: float
    cable_length_m: float
    max_angle_rad: float
    hover_us: float
    rate_hz: float
    masses_kg: tuple[float, float] = (0.714, 0.126)  # vehicle without the load, load
    physics: bool = True
    physics_error_rate_rad_s: float = 0.05
    vision_sigma_rad: float = 0.02
    process_noise: float = 2.0  # the network's filter: swing acceleration noise, rad^2/s^3
    model: SwingModel | None = None
    model_error: str = ""  # why the configured model was refused ("" = none refused)
    online: bool = True
    forget_s: float = 300.0
    accel_filter_s: float = 0.0
    extrapolation_margin: float = 0.25

    def describe(self) -> str:
        """One line for the controller's start-up: what the fallback will use."""
        parts = []
        if self.physics:
            parts.append(
                f"physics predictor (error growth {self.physics_error_rate_rad_s:g} rad/s)"
            )
        if self.model is not None:
            rmse = max(self.model.validation_rmse_rad[:2])
            parts.append(
                f"echo state network ({self.model.reservoir.size} units, validation RMS "
                f"{rmse:.3f} rad{', refined on-line' if self.online else ''})"
            )
        what = " + ".join(parts) if parts else "nothing (swing term off without vision)"
        text = f"camera-free swing fallback: {what}, bound {self.max_error_rad:g} rad"
        if self.model_error:
            text += f"; model refused: {self.model_error}"
        return text

    @property
    def lam(self) -> float:
        return 1.0 - 1.0 / max(self.forget_s * self.rate_hz, 1.0)

    @classmethod
    def from_config(cls, cfg: Any) -> EstimateParams:
        e = cfg.estimate
        model, error = None, ""
        if e.model:
            try:
                model = load(e.model, Vehicle.from_config(cfg))
            except ModelError as exc:
                error = str(exc)
        rate = e.physics_error_rate_rad_s
        if rate is None:  # auto: the model file's, else the default
            rate = model.physics_error_rate_rad_s if model is not None else 0.0
        return cls(
            max_error_rad=e.max_error_rad,
            cable_length_m=cfg.load.cable_length_m,
            max_angle_rad=math.radians(cfg.control.max_angle_deg),
            hover_us=cfg.control.hover_throttle_us,
            rate_hz=cfg.control.rate_hz,
            masses_kg=(cfg.control.mass_kg - cfg.load.mass_kg, cfg.load.mass_kg),
            physics=e.physics,
            physics_error_rate_rad_s=rate if rate > 0 else DEFAULT_PHYSICS_RATE,
            vision_sigma_rad=cfg.control.swing_meas_noise_rad,
            process_noise=cfg.control.swing_process_noise,
            model=model,
            model_error=error,
            online=e.online,
            forget_s=e.forget_s,
            accel_filter_s=e.accel_filter_s,
            extrapolation_margin=e.extrapolation_margin,
        )


@dataclass(frozen=True, eq=False)
class EstimatorState:
    features: ft.FeatureState = field(default_factory=ft.FeatureState)
    x: np.ndarray | None = None  # reservoir state
    readout: esn.Readout | None = None  # the model's readout as refined in flight
    pend: pendulum.PendulumState | None = None
    smooth: tuple[pendulum.AxisKF, pendulum.AxisKF] | None = None  # the network's filter
    smooth_ns: int | None = None
    steps: int = 0  # reservoir steps so far
    online_ms: float = 0.0  # running mean squared angle error of the network before updates
    online_w: float = 0.0  # the running mean's weight (it starts at 0: bias correction)
    online_s: float = 0.0  # vision-valid time the running mean covers
    last_vision_ns: int | None = None


class VisionSwing(Protocol):
    """The vision filter's estimate (``loadcam.control.swing.SwingEstimate`` is one)."""

    @property
    def angle_n(self) -> float: ...
    @property
    def angle_e(self) -> float: ...
    @property
    def rate_n(self) -> float: ...
    @property
    def rate_e(self) -> float: ...
    @property
    def bridged(self) -> bool: ...  # a prediction past the load timeout, not a measurement


@dataclass(frozen=True)
class ModelSwing:
    """A camera-free swing estimate: angles rad, rates rad/s, and the time since the last
    vision state (inf: none yet)."""

    angle_n: float
    angle_e: float
    rate_n: float
    rate_e: float
    age_s: float


@dataclass(frozen=True)
class Choice:
    source: str  # vision | model | none
    model: str = ""  # physics | esn, when source is model
    predicted_error_rad: float | None = None  # of the estimate used (model), or None
    past_bound: bool = False  # a camera-free estimate existed but was past the bound
    extrapolating: bool = False  # the network's inputs are outside its training range
    # each camera-free estimator's (angle_n, angle_e, predicted error) this step, for logs
    physics: tuple[float, float, float] | None = None
    esn: tuple[float, float, float] | None = None


def _esn_error(st: EstimatorState, model: SwingModel) -> float:
    validation = max(model.validation_rmse_rad[0], model.validation_rmse_rad[1])
    if st.online_s >= ONLINE_MIN_S and st.online_w > 0:
        return max(validation, math.sqrt(st.online_ms / st.online_w))
    return validation


def _outside(model: SwingModel, u: np.ndarray, margin: float) -> bool:
    span = model.input_hi - model.input_lo
    return bool(
        np.any(u < model.input_lo - margin * span) or np.any(u > model.input_hi + margin * span)
    )


def select(
    st: EstimatorState,
    p: EstimateParams,
    now_ns: int,
    *,
    vision: VisionSwing | None,
    pose_t_ns: int | None,
    vel: tuple[float, float, float] | None,
    attitude: tuple[float, float, float],
    sent: tuple[float, float, float] | None,
    dt: float,
) -> tuple[EstimatorState, ModelSwing | None, Choice]:
    """One step (module docstring). ``vision``: the vision filter's estimate (None without
    one); ``sent``: the (roll, pitch, throttle) µs sent on the previous step. Returns the
    new state, the camera-free estimate when the choice is ``model`` (else None: vision's
    own estimate stands, or there is none) and the choice."""
    fs, u = ft.step(
        st.features,
        pose_t_ns,
        vel,
        attitude,
        sent,
        p.max_angle_rad,
        p.hover_us,
        p.masses_kg,
        p.accel_filter_s,
    )
    acc = fs.acc
    st = replace(st, features=fs)
    model = p.model
    extrapolating = False
    y: np.ndarray | None = None
    s: np.ndarray | None = None
    if model is not None:
        x = st.x if st.x is not None else np.zeros(model.reservoir.size)
        x = esn.step(model.reservoir, x, u)
        readout = st.readout or model.readout
        s = esn.regressor(model.reservoir, u, x)
        y = esn.predict(readout, s)
        st = replace(
            st, x=x, readout=readout, steps=st.steps + 1, **_smoothed(st, p, model, y, acc, now_ns)
        )

    esn_sigma = math.inf
    if model is not None and y is not None:
        extrapolating = _outside(model, u, p.extrapolation_margin)
        warm = st.steps >= WARMUP_STEPS
        esn_sigma = math.inf if extrapolating or not warm else _esn_error(st, model)
    pend = st.pend
    if pend is not None:
        pend = pendulum.predict(pend, now_ns, acc, p.cable_length_m)

    if vision is not None:
        if not vision.bridged:
            pend = pendulum.start(
                vision.angle_n,
                vision.angle_e,
                vision.rate_n,
                vision.rate_e,
                p.cable_length_m,
                now_ns,
                p.vision_sigma_rad,
            )
            st = replace(st, last_vision_ns=now_ns)
            ro = st.readout
            if y is not None and s is not None and ro is not None:
                target = np.array([vision.angle_n, vision.angle_e, vision.rate_n, vision.rate_e])
                err = float(np.mean((y[:2] - target[:2]) ** 2))
                a = min(1.0, dt / ONLINE_RMS_TAU_S)
                st = replace(
                    st,
                    online_ms=(1.0 - a) * st.online_ms + a * err,
                    online_w=(1.0 - a) * st.online_w + a,
                    online_s=st.online_s + dt,
                )
                if p.online:
                    refined = esn.rls_update(ro, s, target, p.lam)
                    st = replace(st, readout=refined)
        return (
            replace(st, pend=pend),
            None,
            Choice("vision", esn=_logged(_esn_output(st), esn_sigma)),
        )

    st = replace(st, pend=pend)
    since = None if st.last_vision_ns is None else (now_ns - st.last_vision_ns) / 1e9
    candidates: list[tuple[float, str, tuple[float, float, float, float]]] = []
    logged_phys = None
    if p.physics and pend is not None:
        sigma = pendulum.predicted_error_rad(pend, now_ns, p.physics_error_rate_rad_s)
        phys = pendulum.angles(pend)
        candidates.append((sigma, "physics", phys))
        logged_phys = (phys[0], phys[1], sigma)
    esn_out = _esn_output(st)
    if esn_out is not None:
        candidates.append((esn_sigma, "esn", esn_out))
    logged_esn = _logged(esn_out, esn_sigma)
    if not candidates:
        return st, None, Choice("none", physics=logged_phys, esn=logged_esn)
    sigma, name, (an, ae, rn, re) = min(candidates, key=lambda c: c[0])
    if not sigma <= p.max_error_rad:
        return (
            st,
            None,
            Choice(
                "none",
                past_bound=True,
                extrapolating=extrapolating,
                physics=logged_phys,
                esn=logged_esn,
            ),
        )
    est = ModelSwing(an, ae, rn, re, math.inf if since is None else since)
    return (
        st,
        est,
        Choice(
            "model", name, sigma, extrapolating=extrapolating, physics=logged_phys, esn=logged_esn
        ),
    )


def _smoothed(
    st: EstimatorState,
    p: EstimateParams,
    model: SwingModel,
    y: np.ndarray,
    acc: tuple[float, float, float],
    now_ns: int,
) -> dict[str, Any]:
    """The network's angles through a pendulum Kalman filter driven by the measured
    acceleration: its rates come from the dynamics (the network's own rate outputs are the
    noisy derivative of a noisy pull) and its angles are smoothed."""
    sn, se = model.validation_rmse_rad[0], model.validation_rmse_rad[1]
    length = p.cable_length_m
    if st.smooth is None or st.smooth_ns is None:
        smooth = (
            pendulum.kf_start(float(y[0]), sn, length),
            pendulum.kf_start(float(y[1]), se, length),
        )
    else:
        dt = min(max((now_ns - st.smooth_ns) / 1e9, 0.0), 0.1)
        fn, fe = st.smooth
        q = p.process_noise
        smooth = (
            pendulum.kf_step(fn, dt, acc[0], acc[2], length, float(y[0]), sn, q),
            pendulum.kf_step(fe, dt, acc[1], acc[2], length, float(y[1]), se, q),
        )
    return {"smooth": smooth, "smooth_ns": now_ns}


def _esn_output(st: EstimatorState) -> tuple[float, float, float, float] | None:
    if st.smooth is None:
        return None
    fn, fe = st.smooth
    return (fn.angle, fe.angle, fn.rate, fe.rate)


def _logged(
    out: tuple[float, float, float, float] | None, sigma: float
) -> tuple[float, float, float] | None:
    return None if out is None else (out[0], out[1], sigma)
