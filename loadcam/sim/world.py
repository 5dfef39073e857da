"""The simulated world around the physics: the flight controller it flies through, the
camera that sees the load, the mocap-like pose source and the ground truth.

One physics thread steps :mod:`loadcam.sim.physics` at ``sim.physics_hz`` on a simulated
clock that follows the host's monotonic clock (real time): simulated time ``t`` is host
time ``t0_ns + t * 1e9``, so every stamp the world publishes is on the clock the tracker and
the controller use. Each step reads from the
:class:`~loadcam.sim.fc.SimFlightController` the RC the firmware acts on (internal
order roll, pitch, yaw, throttle, aux; failsafe values while the RX signal is lost) and
its armed / failsafe state, and hands it the true attitude (plus ``sim.attitude_noise_deg``), altitude and
vertical speed.

* When this process was not scheduled for more than ``PAUSE_AFTER_S`` (a loaded host), the
  world pauses (simulated time stands still, the host-time mapping moves on) rather than
  jumping ahead open-loop; pauses are counted. The flight controller runs on the simulated
  clock (``sim_clock_s``), so a stall of this process is no RX loss, a stall of the
  controller process is one.
* With a ``source`` (the SITL bridge, :mod:`loadcam.sim.bridge`: real firmware flying a
  rigid body in another process) the physics thread steps nothing: it reads the source's
  new states every ``FOLLOW_PERIOD_S`` and treats each as a step of its own (pose, truth,
  capture fall due as usual); simulated time and pauses are the source's.
* ``vehicle/pose`` at ``sim.pose_rate_hz``: position with ``sim.pose_noise_m`` noise,
  velocity and yaw (a motion-capture stand-in), stamped at the state's instant. With a
  source that publishes it itself (the SITL bridge, at real-time priority: the controller
  flies on it, and this process may starve on a loaded host) the world does not.
* ``sim/truth`` at ``sim.truth_rate_hz``: ``t_sim_s``, ``vehicle_pos_ned_m``,
  ``vehicle_vel_ned_m_s``, ``load_ned_m`` (attachment -> load), ``load_pos_ned_m``,
  ``swing_rad`` (docs/design.md §3), ``swing_deg`` (from the vertical), ``attitude_rad``,
  ``thrust_n``, ``tension_n``, ``slack``, ``rc_us`` [roll, pitch, yaw, throttle], ``armed``,
  ``failsafe``, ``held``, ``phase``, ``ref_ned_m``; the same row goes to ``truth.csv``.
* ``camera/frame`` at ``camera.fps``: the true state at the capture instant is rendered
  (``loadcam.render``, in a separate process: :class:`loadcam.sim.camera.RenderProcess`),
  JPEG-encoded and published ``camera.latency_ms`` after the capture instant, with the
  attachment ``{"seq", "t_capture_ns", "attitude_rad", "gimbal_rad"}`` (attitude as the
  flight controller measures it at capture). When rendering falls behind, the oldest
  pending capture is dropped and counted.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from loadcam.config import Config
from loadcam.gimbal import GimbalState, gimbal_for_mode
from loadcam.gimbal import step as gimbal_step
from loadcam.sim import physics as ph
from loadcam.sim.logs import CsvLog
from loadcam.sim.scenarios import NEAR_M, STILL_M_S, WaitUntil
from loadcam.timing import now_ns
from loadcam.types import Attitude

PAUSE_AFTER_S = 0.1  # physics further behind the host clock than this: pause, not catch up
FOLLOW_PERIOD_S = 0.002  # how often a world with a ``source`` reads its new states


class FlightControllerPort(Protocol):
    """What the world needs from :class:`loadcam.sim.fc.SimFlightController`: ``state()``
    with the RC the firmware acts on (``rc_us``, internal order, failsafe values applied
    while the RX signal is lost), ``armed`` and ``failsafe``."""

    def state(self) -> Any: ...

    def set_vehicle_state(self, *args: Any, **kwargs: Any) -> None: ...


@dataclass(frozen=True)
class SourceState:
    """One physics step taken outside the world (:mod:`loadcam.sim.bridge`): the state,
    what happened in the step, whether the flight controller's motors run, and the host
    clock's origin of simulated time when it was written (moves on with each pause)."""

    state: ph.SimState
    info: ph.StepInfo
    armed: bool
    t0_ns: int
    written_ns: int
    pauses: int = 0
    paused_s: float = 0.0
    motors: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class StateSource(Protocol):
    """Physics stepped elsewhere in real time (:class:`loadcam.sim.bridge.Bridge`): the
    world sends it the start instant and the scenario's controls and follows its states."""

    def go(self, t_start_ns: int) -> None: ...

    def set_controls(
        self, held: bool, push_ned_n: tuple[float, float, float], push_until_ns: int
    ) -> None: ...

    def states(self) -> list[SourceState]: ...

    @property
    def failed(self) -> str: ...

    @property
    def publishes_pose(self) -> bool:
        """Whether the source publishes ``vehicle/pose`` itself (then the world does not)."""
        ...


class Publisher(Protocol):
    def publish(self, topic: str, fields: dict[str, Any], *, t_ns: int | None = None) -> object: ...

    def put_raw(self, topic: str, payload: bytes, attachment: bytes | None = None) -> None: ...


def params_from_config(cfg: Config) -> ph.PhysicsParams:
    """Physics parameters from the config: masses (``control.mass_kg`` is vehicle + load),
    cable, the FC's angle-mode limits and hover throttle, and the ``sim`` section."""
    s = cfg.sim
    load_kg = cfg.load.mass_kg
    vehicle_kg = cfg.control.mass_kg - load_kg
    if vehicle_kg <= 0:
        raise ValueError(
            f"control.mass_kg ({cfg.control.mass_kg}) must exceed load.mass_kg ({load_kg}): "
            "it is the vehicle with its load"
        )
    return ph.PhysicsParams(
        vehicle_mass_kg=vehicle_kg,
        load_mass_kg=load_kg,
        cable_length_m=true_cable_length_m(cfg),
        max_angle_rad=math.radians(cfg.control.max_angle_deg),
        max_yaw_rate_rad_s=math.radians(cfg.control.max_yaw_rate_deg_s),
        hover_throttle_us=cfg.control.hover_throttle_us,
        idle_throttle_us=1000.0,
        max_thrust_to_weight=s.max_thrust_to_weight,
        motor_time_constant_s=s.motor_time_constant_s,
        attitude_omega_rad_s=s.attitude_omega_rad_s,
        attitude_damping=s.attitude_damping,
        attitude_max_rate_rad_s=math.radians(s.attitude_max_rate_deg_s),
        yaw_time_constant_s=s.yaw_time_constant_s,
        rc_deadband_us=s.rc_deadband_us,
        vehicle_drag_n_s2_m2=s.vehicle_drag_n_s2_m2,
        load_drag_n_s2_m2=s.load_drag_n_s2_m2,
        vehicle_ground_height_m=s.gear_height_m,
        load_radius_m=cfg.load.diameter_m / 2.0,
    )


def true_cable_length_m(cfg: Config) -> float:
    """The simulated cable: ``sim.cable_length_m``, or the configured one when that is null."""
    true_m = cfg.sim.cable_length_m
    return cfg.load.cable_length_m if true_m is None else true_m


def start_position(cfg: Config) -> tuple[float, float, float]:
    """``sim.start_ned_m``, raised when the load would hang lower than
    ``sim.min_load_height_m`` (long cables)."""
    n, e, d = cfg.sim.start_ned_m
    lowest = -(max(true_cable_length_m(cfg), cfg.load.cable_length_m) + cfg.sim.min_load_height_m)
    return n, e, min(d, lowest)


def pose_fields(state: ph.SimState, cfg: Config, rng: np.random.Generator) -> dict[str, Any]:
    """``vehicle/pose`` of ``state``: position and velocity with the configured noise
    (``sim.pose_noise_m``, ``sim.pose_vel_noise_m_s``), yaw. The world publishes it, or
    the SITL bridge does (:mod:`loadcam.sim.bridge`, the pose off this process's path)."""
    pos, vel = state.vehicle_pos, state.vehicle_vel
    if cfg.sim.pose_noise_m > 0:
        pos = pos + rng.normal(0.0, cfg.sim.pose_noise_m, 3)
    if cfg.sim.pose_vel_noise_m_s > 0:
        vel = vel + rng.normal(0.0, cfg.sim.pose_vel_noise_m_s, 3)
    return {
        "pos_ned_m": [float(v) for v in pos],
        "vel_ned_m_s": [float(v) for v in vel],
        "yaw_rad": state.attitude[2],
        "source": "sim",
    }


@dataclass
class Controls:
    """What the scenario driver changes while the world runs (read by the physics thread)."""

    held: bool = False
    phase: str = "setup"
    camera_on: bool = True
    push_ned_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_until_s: float = -1.0
    reference: Callable[[float], tuple[float, float, float]] | None = None


@dataclass
class Counters:
    steps: int = 0
    slack_steps: int = 0
    jerks: int = 0
    ground_steps: int = 0
    poses: int = 0
    truths: int = 0
    captures: int = 0
    frames_sent: int = 0
    frames_dropped: int = 0
    frames_withheld: int = 0
    render_errors: int = 0
    last_error: str = ""
    fatal: str = ""
    lag_s: float = 0.0
    max_lag_s: float = 0.0  # the physics behind the host clock, worst case (real time)
    max_pose_gap_s: float = 0.0  # longest host-clock gap between two vehicle/pose messages
    pauses: int = 0  # times the world waited for a stalled process (real time)
    paused_s: float = 0.0  # simulated time that did not pass meanwhile
    source_states: int = 0  # states read from a source (the SITL bridge)
    max_source_delay_ms: float = 0.0  # written by the source -> absorbed here, worst case


class World:
    """The physics thread and the simulated camera (see the module docstring)."""

    def __init__(
        self,
        cfg: Config,
        fc: FlightControllerPort,
        bus: Publisher,
        *,
        truth_log: CsvLog | None = None,
        camera: Callable[[dict[str, Any]], bytes] | None = None,
        capture_sink: Callable[[dict[str, Any]], None] | None = None,
        held_at_start: bool = False,
        source: StateSource | None = None,
    ) -> None:
        self.cfg = cfg
        # Physics stepped in another process (the SITL bridge: a rigid body flown by real
        # firmware) instead of the angle-mode model in this one: the world follows it.
        self.source = source
        self.params = params_from_config(cfg)
        self.fc = fc
        self.bus = bus
        self.truth_log = truth_log
        self.controls = Controls()
        self.counters = Counters()
        self._camera = camera
        self._capture_sink = capture_sink
        self._rng = np.random.default_rng(cfg.sim.seed)
        self._gust_params = ph.GustParams(
            tuple(cfg.sim.wind_ned_m_s),  # type: ignore[arg-type]
            cfg.sim.gust_sigma_m_s,
            cfg.sim.gust_tau_s,
        )
        self._gust = np.zeros(3)
        self.start_ned_m = start_position(cfg)
        if held_at_start:  # on a test stand at the start point, the load hanging
            self.state = ph.initial_state(self.params, self.start_ned_m, hovering=False)
            self.controls.held = True
        else:  # landed at the start point's north/east, the load on the ground under it
            self.state = ph.landed_state(self.params, self.start_ned_m[:2])
        self.last_info = ph.StepInfo(0.0, False, False, False)
        self.rc = (1500.0, 1500.0, 1500.0, 1000.0, 1000.0)
        self.armed = False
        self.failsafe = False
        self.t0_ns = 0  # host ns of simulated time 0 (moves on when the world pauses)
        self.t_start_ns = 0  # host ns when the run started
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._captures: queue.Queue[dict[str, Any]] = queue.Queue(maxsize=2)
        self._dt = 1.0 / cfg.sim.physics_hz
        self._next_pose = 0.0
        self._next_truth = 0.0
        self._next_capture = 0.0
        self._seq = 0
        self._gimbal_state = GimbalState()
        self._last_pose_sent_ns = 0

    # ---- clock

    def host_ns(self, t_s: float) -> int:
        """Host CLOCK_MONOTONIC ns of simulated time ``t_s``."""
        return self.t0_ns + round(t_s * 1e9)

    def sim_clock_s(self) -> float:
        """Simulated time, s (the flight controller's clock)."""
        return self.state.t_s

    def run_time_s(self, state: ph.SimState) -> float:
        """The run's clock at ``state``: host time since the start, s. It equals simulated
        time until the world pauses for a stalled process; the controller's clock (its
        trajectories, timeouts) is the host's, so the script, the references and the logs
        keep this one."""
        return (self.host_ns(state.t_s) - self.t_start_ns) / 1e9

    @property
    def t_s(self) -> float:
        """:meth:`run_time_s` of the current state."""
        with self._lock:
            return self.run_time_s(self.state)

    def snapshot(self) -> tuple[ph.SimState, ph.StepInfo]:
        with self._lock:
            return self.state, self.last_info

    # ---- threads

    def start(self) -> None:
        self.t0_ns = self.t_start_ns = now_ns()
        self._stop.clear()
        if self.source is not None:
            self.source.go(self.t_start_ns)
        self._threads = [
            threading.Thread(target=self._physics_loop, name="sim-physics", daemon=True),
            threading.Thread(target=self._camera_loop, name="sim-camera", daemon=True),
        ]
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads = []

    def reached(self, wait: WaitUntil) -> bool:
        """Whether the condition a script's :class:`WaitUntil` waits for holds now."""
        state, _ = self.snapshot()
        if wait.armed:
            return self.armed
        if wait.near_ned_m is not None:
            off = state.vehicle_pos - np.asarray(wait.near_ned_m)
            return bool(
                np.linalg.norm(off) < NEAR_M and np.linalg.norm(state.vehicle_vel) < STILL_M_S
            )
        return self.run_time_s(state) >= wait.t_s

    def wait_until(self, t_s: float, should_stop: Callable[[], bool] | None = None) -> None:
        """Sleep until simulated time reaches ``t_s`` (or the world stops)."""
        while not self._stop.is_set() and self.t_s < t_s:
            if should_stop is not None and should_stop():
                return
            time.sleep(0.01)

    def _physics_loop(self) -> None:
        if self.source is not None:
            self._follow_loop(self.source)
            return
        try:
            while not self._stop.is_set():
                target = (now_ns() - self.t0_ns) / 1e9
                behind = target - self.state.t_s
                if behind > PAUSE_AFTER_S:
                    # This process was not scheduled for a while (a loaded host): the world
                    # waits for it instead of jumping ahead open-loop. Simulated time pauses;
                    # the host-time mapping moves on, so every stamp stays on the host clock.
                    shift = behind - self._dt
                    self.t0_ns += round(shift * 1e9)
                    self.counters.pauses += 1
                    self.counters.paused_s += shift
                    target -= shift
                while self.state.t_s + self._dt <= target and not self._stop.is_set():
                    self.tick()
                lag = max(0.0, (now_ns() - self.t0_ns) / 1e9 - self.state.t_s)
                self.counters.lag_s = lag
                self.counters.max_lag_s = max(self.counters.max_lag_s, lag)
                time.sleep(0.001)
        except Exception as exc:  # the loop's last words go to the status line and the report
            self.counters.fatal = f"physics thread stopped: {type(exc).__name__}: {exc}"
            raise

    def _follow_loop(self, source: StateSource) -> None:
        """Absorb the source's states as they come (each one as if this world had stepped
        it), and hand it the scenario's controls when they change."""
        sent: tuple[Any, ...] | None = None
        k = self.counters
        try:
            while not self._stop.is_set():
                c = self.controls
                want = (c.held, tuple(c.push_ned_n), c.push_until_s)
                if want != sent:
                    until = self.t_start_ns + round(c.push_until_s * 1e9)
                    source.set_controls(c.held, tuple(c.push_ned_n), until)  # type: ignore[arg-type]
                    sent = want
                for got in source.states():
                    self.t0_ns = got.t0_ns
                    self.armed = got.armed
                    k.pauses, k.paused_s = got.pauses, got.paused_s
                    k.source_states += 1
                    k.max_source_delay_ms = max(
                        k.max_source_delay_ms, (now_ns() - got.written_ns) / 1e6
                    )
                    self._absorb(got.state, got.info)
                lag = max(0.0, (now_ns() - self.t0_ns) / 1e9 - self.state.t_s)
                k.lag_s = lag
                k.max_lag_s = max(k.max_lag_s, lag)
                if source.failed:
                    k.fatal = source.failed
                    return
                self._stop.wait(FOLLOW_PERIOD_S)
        except Exception as exc:  # the loop's last words go to the status line and the report
            k.fatal = f"physics thread stopped: {type(exc).__name__}: {exc}"
            raise

    def tick(self) -> None:
        """One physics step and whatever falls due with it (FC feed, pose, truth, capture).
        The physics thread calls it in real time; ``loadcam.sim.fast`` on its own clock."""
        c = self.controls
        fc_state = self.fc.state()
        rc = fc_state.rc_us
        self.rc = (float(rc[0]), float(rc[1]), float(rc[2]), float(rc[3]), float(rc[4]))
        self.armed = bool(fc_state.armed)
        self.failsafe = bool(fc_state.failsafe)
        push = c.push_ned_n if self.run_time_s(self.state) < c.push_until_s else (0.0, 0.0, 0.0)
        if self._gust_params.sigma_m_s > 0:
            self._gust = ph.gust_step(self._gust, self._gust_params, self._rng, self._dt)
        wind = np.asarray(self._gust_params.mean_ned_m_s) + self._gust
        rc_us = self.rc[:4]
        err_r, err_p = self.cfg.sim.fc_horizon_error_deg
        if err_r or err_p:  # (tick runs only without a source: loadcam's own FC model)
            # angle mode holds its estimate: the true attitude is the command minus the error
            us = 500.0 / math.degrees(self.params.max_angle_rad)
            rc_us = (rc_us[0] - err_r * us, rc_us[1] + err_p * us, rc_us[2], rc_us[3])
        inputs = ph.Inputs(
            rc_us=rc_us,
            motors_on=self.armed and not self.failsafe,
            held=c.held,
            wind_ned_m_s=(float(wind[0]), float(wind[1]), float(wind[2])),
            load_force_ned_n=push,
        )
        state, info = ph.step(self.state, inputs, self.params, self._dt)
        self._absorb(state, info)

    def _absorb(self, state: ph.SimState, info: ph.StepInfo) -> None:
        """A new physics state: publish whatever falls due with it (pose, truth, capture)."""
        with self._lock:
            self.state, self.last_info = state, info
        k = self.counters
        k.steps += 1
        k.slack_steps += info.slack
        k.jerks += info.jerk
        k.ground_steps += info.ground_contact
        self._feed_fc(state)
        if self.cfg.mount.gimbal == "servo":
            self._gimbal_state, _ = gimbal_step(
                self._gimbal_state, Attitude(*state.attitude), self.cfg.mount.servo, self._dt
            )
        t = state.t_s
        if t >= self._next_pose:
            self._next_pose += 1.0 / self.cfg.sim.pose_rate_hz
            if not (self.source is not None and self.source.publishes_pose):
                self._publish_pose(state)
        if t >= self._next_truth:
            self._next_truth += 1.0 / self.cfg.sim.truth_rate_hz
            self._publish_truth(state, info)
        if t >= self._next_capture:
            self._next_capture += 1.0 / self.cfg.camera.fps
            self._capture(state)

    # ---- outputs

    def measured_attitude(self, state: ph.SimState) -> Attitude:
        sigma = math.radians(self.cfg.sim.attitude_noise_deg)
        r, p, y = state.attitude
        if self.source is None:  # loadcam's FC model; the firmware has its own estimate
            err_r, err_p = self.cfg.sim.fc_horizon_error_deg
            r, p = r + math.radians(err_r), p + math.radians(err_p)
        if sigma > 0:
            dr, dp, dy = self._rng.normal(0.0, sigma, 3)
            r, p, y = r + dr, p + dp, y + dy
        return Attitude(r, p, math.remainder(y, 2 * math.pi))

    def _feed_fc(self, state: ph.SimState) -> None:
        pos, vel = state.vehicle_pos, state.vehicle_vel
        self.fc.set_vehicle_state(
            attitude=self.measured_attitude(state),
            altitude_m=float(-pos[2]),
            vario_m_s=float(-vel[2]),
        )

    def _publish_pose(self, state: ph.SimState) -> None:
        self.bus.publish(
            "vehicle/pose", pose_fields(state, self.cfg, self._rng), t_ns=self.host_ns(state.t_s)
        )
        self.counters.poses += 1
        sent = now_ns()
        if self._last_pose_sent_ns:
            gap = (sent - self._last_pose_sent_ns) / 1e9
            self.counters.max_pose_gap_s = max(self.counters.max_pose_gap_s, gap)
        self._last_pose_sent_ns = sent

    def truth_fields(self, state: ph.SimState, info: ph.StepInfo) -> dict[str, Any]:
        c = self.controls
        lv = state.load_vector
        t_run = self.run_time_s(state)
        ref = c.reference(t_run) if c.reference is not None else tuple(self.start_ned_m)
        return {
            "t_sim_s": state.t_s,
            "vehicle_pos_ned_m": [float(v) for v in state.vehicle_pos],
            "vehicle_vel_ned_m_s": [float(v) for v in state.vehicle_vel],
            "load_ned_m": [float(v) for v in lv],
            "load_pos_ned_m": [float(v) for v in state.load_pos],
            "swing_rad": list(ph.swing_angles(lv)),
            "swing_deg": math.degrees(ph.swing_magnitude(lv)),
            "attitude_rad": list(state.attitude),
            "thrust_n": state.thrust_n,
            "tension_n": info.tension_n,
            "slack": info.slack,
            "rc_us": list(self.rc[:4]),
            "armed": self.armed,
            "failsafe": self.failsafe,
            "held": c.held,
            "phase": c.phase,
            "camera_on": c.camera_on,
            "ref_ned_m": [float(v) for v in ref],
        }

    def _publish_truth(self, state: ph.SimState, info: ph.StepInfo) -> None:
        f = self.truth_fields(state, info)
        t_ns = self.host_ns(state.t_s)
        self.bus.publish("sim/truth", f, t_ns=t_ns)
        self.counters.truths += 1
        if self.truth_log is not None:
            q, v, lv = f["vehicle_pos_ned_m"], f["vehicle_vel_ned_m_s"], f["load_ned_m"]
            r, p, y = f["attitude_rad"]
            rc, ref = f["rc_us"], f["ref_ned_m"]
            self.truth_log.write(
                {
                    "t_s": self.run_time_s(state),
                    "t_sim_s": state.t_s,
                    "t_ns": t_ns,
                    "phase": f["phase"],
                    "armed": f["armed"],
                    "failsafe": f["failsafe"],
                    "held": f["held"],
                    "slack": f["slack"],
                    "camera_on": f["camera_on"],
                    "qn": q[0],
                    "qe": q[1],
                    "qd": q[2],
                    "vqn": v[0],
                    "vqe": v[1],
                    "vqd": v[2],
                    "ln": lv[0],
                    "le": lv[1],
                    "ld": lv[2],
                    "swing_n_rad": f["swing_rad"][0],
                    "swing_e_rad": f["swing_rad"][1],
                    "swing_deg": f["swing_deg"],
                    "roll": r,
                    "pitch": p,
                    "yaw": y,
                    "thrust_n": f["thrust_n"],
                    "tension_n": f["tension_n"],
                    "rc_roll": rc[0],
                    "rc_pitch": rc[1],
                    "rc_yaw": rc[2],
                    "rc_throttle": rc[3],
                    "ref_n": ref[0],
                    "ref_e": ref[1],
                    "ref_d": ref[2],
                    "lag_ms": max(0.0, (now_ns() - t_ns) / 1e6) if self._threads else 0.0,
                }
            )

    def _capture(self, state: ph.SimState) -> None:
        self.counters.captures += 1
        self._seq += 1
        if not self.controls.camera_on:
            self.counters.frames_withheld += 1
            return
        att = self.measured_attitude(state)
        true_att = Attitude(*state.attitude)
        if self.cfg.mount.gimbal == "servo":
            gimbal = self._gimbal_state.angle_rad
        else:
            gimbal = gimbal_for_mode(self.cfg.mount.gimbal, true_att)
        request = {
            "gimbal_rad": (float(gimbal[0]), float(gimbal[1])),
            "seq": self._seq,
            "t_capture_ns": self.host_ns(state.t_s),
            "attitude": true_att,
            "attitude_measured": att,
            "vehicle_pos_ned_m": state.vehicle_pos,
            "load_ned_m": state.load_vector,
        }
        if self._capture_sink is not None:
            self._capture_sink(request)
            return
        try:
            self._captures.put_nowait(request)
        except queue.Full:
            try:
                self._captures.get_nowait()
                self.counters.frames_dropped += 1
            except queue.Empty:
                pass
            self._captures.put_nowait(request)

    def _camera_loop(self) -> None:
        latency_ns = round(self.cfg.camera.latency_ms * 1e6)
        while not self._stop.is_set():
            try:
                req = self._captures.get(timeout=0.1)
            except queue.Empty:
                continue
            if self._camera is None:
                continue
            try:
                jpeg = self._camera(req)
            except Exception as exc:  # a bad frame is counted and the camera keeps going
                self.counters.render_errors += 1
                self.counters.last_error = f"render: {type(exc).__name__}: {exc}"
                continue
            att = req["attitude_measured"]
            attachment = json.dumps(
                {
                    "seq": req["seq"],
                    "t_capture_ns": req["t_capture_ns"],
                    "attitude_rad": att.as_list(),
                    "gimbal_rad": list(req["gimbal_rad"]),
                }
            ).encode()
            wait_s = (req["t_capture_ns"] + latency_ns - now_ns()) / 1e9
            if wait_s > 0:
                self._stop.wait(wait_s)
            if not self.controls.camera_on:
                self.counters.frames_withheld += 1
                continue
            self.bus.put_raw("camera/frame", jpeg, attachment)
            self.counters.frames_sent += 1
