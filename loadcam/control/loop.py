"""The controller's loop body, with its bus, flight-controller link and clock handed in.

:class:`ControlLoop` ``.tick(now_ns)`` does one control period: read the newest pose, load
and pilot input and the queued ground commands, step :func:`controller_step`, send the RC
frame and read the attitude in one MSP cycle, publish ``vehicle/attitude``,
``control/state`` and ``status`` at their rates, write a black-box row. ``loadcam
control`` (real Zenoh, MSP and clock), ``sim --fast`` (in-memory ports, simulated clock)
and the tests run this one loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import msgspec

from loadcam import schema
from loadcam.bus import topics
from loadcam.config import Config
from loadcam.control import inputs as inp
from loadcam.control import pendulum
from loadcam.control.blackbox import BlackBox, make_row
from loadcam.control.laws import Sticks
from loadcam.control.step import (
    ControllerState,
    Inputs,
    Outputs,
    StepConfig,
    controller_step,
    initial_state,
)
from loadcam.gimbal import servo
from loadcam.msp import messages as msp
from loadcam.msp.errors import MspError
from loadcam.msp.pacing import LinkPacer
from loadcam.schema import Mode
from loadcam.timing import GcPauses, StallMeter
from loadcam.types import Attitude

MSP_POSE_HZ = 10.0
FC_STATUS_HZ = 2.0
COMMAND_TOPICS = ("control/mode", "control/setpoint", "control/trajectory", "control/arm")


class LoopInputs(Protocol):
    """Where the loop's bus messages come from (typed, :mod:`loadcam.schema`)."""

    def newest(self, topic: str) -> tuple[int, Any] | None:
        """``(rx_ns, msg)`` of the newest message of a stream topic (``vehicle/pose``,
        ``load``, ``control/manual``) when it is new since the last call, else None."""
        ...

    def drain(self, topic: str) -> list[tuple[int, Any]]:
        """Every queued ``(rx_ns, msg)`` of a command topic, oldest first."""
        ...


class LoopOutputs(Protocol):
    def publish(self, topic: str, msg: schema.Message, t_ns: int) -> str:
        """Send one message; returns "" or why it was not sent (the loop counts it)."""
        ...


class FcLink(Protocol):
    """The flight-controller link the loop uses (:class:`loadcam.msp.client.MspClient`)."""

    @property
    def link_state(self) -> str: ...
    @property
    def counters(self) -> dict[str, int]: ...
    def cycle(self, rc: msp.RcCommand) -> msp.MspAttitude: ...
    def status(self) -> msp.Status: ...
    def rc(self) -> msp.Rc: ...
    def raw_gps(self) -> msp.RawGps: ...
    def altitude(self) -> msp.Altitude: ...
    def read_many(self, commands: Iterable[int]) -> dict[int, bytes]: ...
    def set_raw_rc(self, rc: msp.RcCommand) -> None: ...


class MemoryPorts:
    """In-memory bus ports (``sim --fast``, tests): streams and commands handed in, every
    message sent checked by the encoder and kept as the newest per topic (``sent``). A
    topic in ``loopback`` that is published (the simulator's pose) is also delivered."""

    def __init__(self, loopback: tuple[str, ...] = ()) -> None:
        self.loopback = loopback
        self.sent: dict[str, Any] = {}
        self._streams: dict[str, tuple[int, Any]] = {}
        self._fresh: set[str] = set()
        self._commands: dict[str, list[tuple[int, Any]]] = {}

    def deliver(self, topic: str, rx_ns: int, msg: Any) -> None:
        """A stream message (pose, load, manual) arriving at ``rx_ns``."""
        self._streams[topic] = (rx_ns, msg)
        self._fresh.add(topic)

    def command(self, topic: str, rx_ns: int, msg: Any) -> None:
        self._commands.setdefault(topic, []).append((rx_ns, msg))

    def newest(self, topic: str) -> tuple[int, Any] | None:
        if topic not in self._fresh:
            return None
        self._fresh.discard(topic)
        return self._streams[topic]

    def drain(self, topic: str) -> list[tuple[int, Any]]:
        return self._commands.pop(topic, [])

    def publish(self, topic: str, msg: Any, t_ns: int | None = None) -> str:
        try:
            typed = topics.message(topic, msg) if isinstance(msg, dict) else msg
            topics.encode(topic, typed, t_ns=t_ns)  # what the bus would refuse, refused here
        except topics.MessageError as exc:
            return str(exc)
        if t_ns is not None and isinstance(typed, schema.Message):
            typed = msgspec.structs.replace(typed, t_ns=t_ns)  # as a receiver decodes it
        self.sent[topic] = typed
        if topic in self.loopback and t_ns is not None:
            self.deliver(topic, t_ns, typed)
        return ""

    def put_raw(self, topic: str, payload: bytes, attachment: bytes | None = None) -> None:
        self.sent[topic] = payload


@dataclass
class Counters:
    values: dict[str, int] = field(default_factory=dict)

    def add(self, name: str, n: int = 1) -> None:
        self.values[name] = self.values.get(name, 0) + n


@dataclass
class _Gps:
    origin: tuple[float, float, float] | None = None  # lat, lon (rad), height (m)


def pose_from_gps(
    origin: tuple[float, float, float], gps: msp.RawGps, alt: msp.Altitude, yaw: float, now: int
) -> inp.PoseSample:
    """NED on a flat earth around ``origin`` from MSP_RAW_GPS and MSP_ALTITUDE."""
    lat, lon, h = math.radians(gps.lat_deg), math.radians(gps.lon_deg), alt.altitude_m
    lat0, lon0, h0 = origin
    pos = (
        (lat - lat0) * EARTH_RADIUS_M,
        (lon - lon0) * EARTH_RADIUS_M * math.cos(lat0),
        -(h - h0),
    )
    v, course = gps.ground_speed_m_s, gps.ground_course_rad
    vel = (v * math.cos(course), v * math.sin(course), -alt.vario_m_s)
    return inp.PoseSample(pos, vel, yaw, now)


EARTH_RADIUS_M = 6_371_000.0


class ControlLoop:
    """One control period per :meth:`tick`; everything it talks to is handed in."""

    def __init__(
        self,
        cfg: Config,
        inputs: LoopInputs,
        outputs: LoopOutputs,
        fc: FcLink,
        clock: Callable[[], int],
        *,
        blackbox: BlackBox | None = None,
        say: Callable[[str], None] = lambda _text: None,
        fc_name: str = "",
    ) -> None:
        self.cfg = cfg
        self.step_cfg = StepConfig.from_config(cfg)
        self.inputs = inputs
        self.outputs = outputs
        self.fc = fc
        self.clock = clock
        self.blackbox = blackbox
        self.say = say
        self.fc_name = fc_name
        self.counters = Counters()
        self.last_error = ""
        self.last_event = ""
        self._cable_warned = False  # the cable_mismatch warning is said once per episode
        self._attitude_warned = False  # and the attitude_mismatch one
        self.stopping = False
        self.state: ControllerState = initial_state(self.step_cfg)
        self.attitude: Attitude | None = None
        self.link_ok = fc.link_state == "up"
        self.loops = 0
        self.fc_armed: bool | None = None
        self.fc_arming_disabled: list[str] | None = None
        self.overruns = 0  # set by the caller that keeps the rate
        self.max_rc_gap_ms = 0.0
        self._last_rc_ns = 0
        self.pacer: LinkPacer | None = None  # the caller's, while it paces the loop to the link
        # The caller's, on the host clock (loadcam control): why each RC gap over 100 ms
        # happened, and the collector's pauses (timing.py); None on a simulated clock.
        self.stalls: StallMeter | None = None
        self.gc: GcPauses | None = None
        self.fps = 0.0
        self._pose: inp.PoseSample | None = None
        self._load: inp.LoadSample | None = None
        self._manual: inp.PilotInput | None = None
        self._gps = _Gps()
        self._gimbal: servo.GimbalState | None = None
        self._next_msp_pose = 0
        self._next_fc_status = 0
        self._next_state = self._next_status = 0
        self._state_period = int(1e9 / cfg.control.state_hz)
        self._status_period = int(1e9 / cfg.bus.status_hz)
        self._last_ns: int | None = None
        self._fps_t: int | None = None
        self._fps_n = 0

    # ---- inputs

    def _parse(self, parser: Any, *args: Any) -> Any:
        try:
            return parser(*args)
        except inp.InputError as exc:
            self.counters.add(exc.reason)
            self.last_error = str(exc)
            return None

    def read_inputs(self, now: int) -> Inputs:
        c = self.cfg.control
        got = self.inputs.newest("vehicle/pose")
        if c.pose_source == "bus" and got is not None:
            self._pose = self._parse(inp.parse_pose, got[1], got[0]) or self._pose
        elif c.pose_source == "msp" and now >= self._next_msp_pose:
            self._next_msp_pose = now + int(1e9 / MSP_POSE_HZ)
            self._pose = self._msp_pose(now) or self._pose
        got = self.inputs.newest("load")
        if got is not None:
            self._load = self._parse(inp.parse_load, got[1], got[0]) or self._load
        pilot = self._pilot(now)
        commands: list[tuple[int, inp.Command]] = []
        for topic in COMMAND_TOPICS:
            for rx_ns, msg in self.inputs.drain(topic):
                cmd = self._parse(inp.COMMAND_PARSERS[topic], msg)
                if cmd is not None:
                    commands.append((rx_ns, cmd))
        commands.sort(key=lambda x: x[0])
        return Inputs(
            pose=self._pose,
            load=self._load,
            attitude=self.attitude,
            pilot=pilot,
            commands=tuple(cmd for _t, cmd in commands),
            link_ok=self.link_ok,
            fc_armed=self.fc_armed if self.link_ok else None,
        )

    def read_fc_status(self, now: int) -> None:
        """The FC's own arm state and arming blockers (MSP_STATUS), at ``FC_STATUS_HZ``."""
        if not self.link_ok or now < self._next_fc_status:
            return
        self._next_fc_status = now + int(1e9 / FC_STATUS_HZ)
        try:
            st = self.fc.status()
        except MspError as exc:
            self.counters.add("msp_status_failed")
            self.last_error = f"MSP_STATUS: {exc}"
            return
        self.fc_armed = st.armed
        self.fc_arming_disabled = st.arming_disable_names

    def _pilot(self, now: int) -> inp.PilotInput | None:
        if self.cfg.control.manual_source == "bus":
            got = self.inputs.newest("control/manual")
            if got is not None:
                self._manual = self._parse(inp.parse_manual, got[1], got[0]) or self._manual
            return self._manual
        if not self.link_ok:
            return None
        try:
            rc = self.fc.rc()
        except MspError as exc:
            self.counters.add("msp_rc_failed")
            self.last_error = f"MSP_RC: {exc}"
            return None
        sticks = (rc.roll_us, rc.pitch_us, rc.yaw_us, rc.throttle_us)
        if not all(1000 <= v <= 2000 for v in sticks):
            self.counters.add("rc_readback_invalid")
            return None
        aux = tuple(min(max(v, 1000), 2000) if v else 1000 for v in rc.aux_us)
        return inp.PilotInput(Sticks(*sticks), aux, now)

    def _msp_pose(self, now: int) -> inp.PoseSample | None:
        """Outdoors: the pose from MSP_RAW_GPS and MSP_ALTITUDE, yaw from MSP_ATTITUDE."""
        if not self.link_ok:
            return None
        try:
            # One MSP_MULTIPLE_MSP request where the FC has it: one serial-task run, not two.
            got = self.fc.read_many((msp.Cmd.RAW_GPS, msp.Cmd.ALTITUDE))
            gps = msp.RawGps.decode(got[msp.Cmd.RAW_GPS])
            alt = msp.Altitude.decode(got[msp.Cmd.ALTITUDE])
        except MspError as exc:
            self.counters.add("msp_pose_failed")
            self.last_error = f"MSP pose: {exc}"
            return None
        if not gps.fix or gps.num_sat < 5:
            self.counters.add("gps_no_fix")
            return None
        if self._gps.origin is None:
            h = alt.altitude_m
            self._gps.origin = (math.radians(gps.lat_deg), math.radians(gps.lon_deg), h)
            self.say(f"GPS origin {gps.lat_deg:.7f}, {gps.lon_deg:.7f}, {h:.1f} m")
        yaw = self.attitude.yaw if self.attitude else 0.0
        return pose_from_gps(self._gps.origin, gps, alt, yaw, now)

    # ---- outputs

    def rc_command(self, out: Outputs, dt: float) -> msp.RcCommand:
        """The controller's sticks and AUX channels, plus the servo gimbal's channels."""
        channels = dict(out.aux)
        mount = self.cfg.mount
        if mount.gimbal == "servo" and self.attitude is not None:
            self._gimbal, g = servo.step(
                self._gimbal or servo.GimbalState(), self.attitude, mount.servo, dt
            )
            channels[mount.servo.roll_channel] = g.servo_us[0]
            channels[mount.servo.pitch_channel] = g.servo_us[1]
        s = out.sticks
        return msp.RcCommand.from_aux((s.roll_us, s.pitch_us, s.yaw_us, s.throttle_us), channels)

    def send(self, rc: msp.RcCommand, now: int) -> None:
        was_ok = self.link_ok
        try:
            reply = self.fc.cycle(rc)
        except MspError as exc:
            self.counters.add("msp_cycle_failed")
            self.last_error = f"MSP: {exc}"
            if was_ok:
                self.say(f"FC link lost: {exc}; retrying")
            self.link_ok = False
            return
        self.link_ok = True
        # Gaps between acknowledged SET_RAW_RC frames: Betaflight flags RX loss ~150 ms
        # after the last one (docs/fc-setup.md), so each gap over 100 ms is counted.
        if self._last_rc_ns:
            gap_ms = (now - self._last_rc_ns) / 1e6
            self.max_rc_gap_ms = max(self.max_rc_gap_ms, gap_ms)
            if gap_ms > 100.0:
                self.counters.add("rc_gaps_over_100ms")
                if self.stalls is not None:
                    self.counters.add(f"rc_gaps_over_100ms_{self.stalls.explain(gap_ms / 1e3)}")
        self._last_rc_ns = now
        if not was_ok:
            self.say(f"FC link up ({self.fc_name})")
        self.attitude = att = msp.attitude_from_msp(reply)
        self.publish(
            "vehicle/attitude",
            schema.VehicleAttitude(roll_rad=att.roll, pitch_rad=att.pitch, yaw_rad=att.yaw),
            now,
        )

    def publish(self, topic: str, msg: schema.Message, now: int) -> None:
        """Publish, counting (not raising) a message that cannot go out."""
        why = self.outputs.publish(topic, msg, now)
        if why:
            self.counters.add(f"publish_failed_{topic.replace('/', '_')}")
            self.last_error = f"publish {topic}: {why}"

    def state_message(self, out: Outputs) -> schema.ControlState:
        est = out.swing
        swing = None
        if est is not None:
            swing = {
                "angle_rad": [est.angle_n, est.angle_e],
                "rate_rad_s": [est.rate_n, est.rate_e],
                "age_s": est.age_s,
                "bridged": est.bridged,
            }
        events = [
            {"kind": e.kind, "old": e.old, "new": e.new, "cause": e.cause, "t_ns": e.t_ns}
            for e in out.events
        ]
        return schema.ControlState(
            mode=Mode(out.mode),
            armed=out.armed,
            setpoint_ned_m=out.setpoint,
            rc_us={**out.sticks.as_dict(), "aux": {str(k): v for k, v in out.aux.items()}},
            flags=list(out.flags),
            swing=swing,
            swing_offset_m=out.swing_offset,
            swing_source=out.swing_source,
            events=events,
            last_event=self.last_event,
            pose_ned_m=self.state.pose.pos if self.state.pose else None,
            fc_armed=self.fc_armed,
            pendulum=pendulum.state_fields(
                out.pendulum, self.cfg.load.cable_length_m, out.cable_length_m
            ),
        )

    def status_message(self, extra_counters: dict[str, Any] | None = None) -> schema.Status:
        state = "stopping" if self.stopping else "running" if self.link_ok else "fc_link_down"
        pacer = self.pacer
        return schema.Status(
            process="control",
            state=state,
            fps=round(self.fps, 2),
            counters={
                **self.counters.values,
                "loops": self.loops,
                "overruns": self.overruns,
                "max_rc_gap_ms": round(self.max_rc_gap_ms, 1),
                **(self.gc.as_dict() if self.gc is not None else {}),
                "msp": self.fc.counters,
                **(extra_counters or {}),
            },
            last_error=self.last_error,
            overruns=self.overruns,
            rate_hz=round(pacer.rate_hz, 1) if pacer else None,
            rate_hz_configured=self.cfg.control.rate_hz,
            paced_by_link=pacer.text() if pacer and pacer.limited else None,
            link_state=self.fc.link_state,
            mode=Mode(self.state.mode),
            armed=self.state.armed,
            fc_armed=self.fc_armed,
            fc_arming_disabled=self.fc_arming_disabled,
            last_event=self.last_event,
        )

    def log_row(self, out: Outputs, now: int) -> None:
        if self.blackbox is None:
            return
        load = self._load.load_ned if self._load is not None else None
        try:
            self.blackbox.write(make_row(now, out, self.state.pose, self.attitude, load))
        except OSError as exc:  # a full or pulled disk must not stop the controller
            self.counters.add("blackbox_failed")
            self.last_error = f"black box: {exc.strerror or exc}; logging stopped"
            self.say(self.last_error)
            self.blackbox = None

    # ---- one period

    def tick(
        self, now_ns: int | None = None, status_counters: Callable[[], dict[str, Any]] | None = None
    ) -> Outputs:
        """One control period at ``now_ns`` (default: the clock); returns what the step
        decided. ``status_counters`` adds the caller's counters (the bus's) to ``status``."""
        now = self.clock() if now_ns is None else now_ns
        dt = 0.0 if self._last_ns is None else (now - self._last_ns) / 1e9
        self._last_ns = now
        if self._fps_t is None:
            self._fps_t = now
            self._next_state = self._next_status = now
        self.read_fc_status(now)
        inputs = self.read_inputs(now)
        self.state, out = controller_step(self.state, inputs, self.step_cfg, now)
        for reason in out.rejects:
            self.counters.add(reason)
        for e in out.events:
            self.last_event = f"{e.kind} {e.old} -> {e.new} ({e.cause})"
            self.say(self.last_event)
        mismatch = "cable_mismatch" in out.flags
        if mismatch and not self._cable_warned and out.pendulum is not None:
            c = self.cfg
            self.say(
                pendulum.mismatch_warning(
                    out.pendulum, c.load.cable_length_m, c.control.cable_warn_fraction
                )
            )
        self._cable_warned = mismatch
        wrong = "attitude_mismatch" in out.flags
        if wrong and not self._attitude_warned:
            chk = self.state.att_check
            self.say(
                f"warning: the FC's attitude does not explain the vehicle's acceleration "
                f"({chk.residual:.1f} m/s^2 apart for {chk.over_s:.1f} s: its horizon is off, "
                "or it does not follow): swing term held off, position hold goes on"
            )
        self._attitude_warned = wrong
        self.send(self.rc_command(out, dt), now)
        self.loops += 1
        self._fps_n += 1
        if now - self._fps_t >= 1_000_000_000:
            self.fps, self._fps_t, self._fps_n = self._fps_n * 1e9 / (now - self._fps_t), now, 0
        if now >= self._next_state or out.events:
            self.publish("control/state", self.state_message(out), now)
            self._next_state = now + self._state_period
        if now >= self._next_status:
            extra = status_counters() if status_counters is not None else None
            self.publish("status", self.status_message(extra), now)
            self._next_status = now + self._status_period
        self.log_row(out, now)
        return out

    def disarm_frame(self) -> msp.RcCommand:
        """A neutral, disarmed frame: sticks centred, throttle low, the arm switch off."""
        c = self.cfg.control
        return msp.RcCommand.from_aux(
            (1500, 1500, 1500, int(c.min_throttle_us)), {c.arm_channel: int(c.disarm_us)}
        )
