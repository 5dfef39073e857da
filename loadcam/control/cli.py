"""``loadcam control``: the swing-free controller process (thin glue around
:func:`loadcam.control.step.controller_step`).

Each tick (``control.rate_hz``, kept by :class:`loadcam.timing.RateKeeper`): read the newest
``vehicle/pose`` and ``load`` (or MSP RAW_GPS + ALTITUDE outdoors), the pilot's sticks
(MSP_RC, or ``control/manual``), the ground's commands; step the controller; send the RC
frame and read the attitude in one pipelined MSP cycle; republish the attitude on
``vehicle/attitude``; write a black-box row. ``control/state`` goes out at
``control.state_hz``, ``status`` at ``bus.status_hz``. A lost FC link is reported and
retried while the loop goes on; SIGINT/SIGTERM send a neutral, disarmed frame before the
port is closed.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from loadcam import schema, watchdog
from loadcam.bus import topics
from loadcam.config import Config, load_config
from loadcam.control import inputs as inp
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
from loadcam.errors import CliError
from loadcam.schema import Mode
from loadcam.timing import RateKeeper, now_ns
from loadcam.types import Attitude

EARTH_RADIUS_M = 6_371_000.0
MSP_POSE_HZ = 10.0
SHUTDOWN_FRAMES = 3
PROGRESS_S = 5.0
FC_STATUS_HZ = 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from loadcam.bus.session import add_bus_arguments

    parser.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    parser.add_argument(
        "--fc",
        metavar="URL",
        help="flight controller: serial:///dev/ttyUSB0?baud=115200, tcp://HOST:PORT, sim "
        "(default: fc.url from the config)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: run until ^C)"
    )
    parser.add_argument(
        "--blackbox", metavar="DIR", help="black-box folder (default: blackbox.dir)"
    )
    parser.add_argument("--no-blackbox", action="store_true", help="do not write a black box")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_bus_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from loadcam.bus.session import config_from_args
    from loadcam.msp.errors import MspUrlError
    from loadcam.msp.transport import parse_url

    cfg = config_from_args(load_config(args.config), args)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a number of seconds > 0, got {args.duration}")
    url = args.fc or cfg.fc.url
    try:
        parse_url(url)
    except MspUrlError as exc:
        raise CliError(str(exc)) from exc
    folder = (
        None
        if args.no_blackbox or not cfg.blackbox.enabled
        else (args.blackbox or cfg.blackbox.dir)
    )
    proc = ControlProcess(cfg, url, blackbox_dir=folder, quiet=args.quiet)
    stop = proc.request_stop
    previous = {s: signal.signal(s, lambda _n, _f: stop()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        proc.run(args.duration)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return 0


# --------------------------------------------------------------------------- the process


@dataclass
class _Counters:
    values: dict[str, int] = field(default_factory=dict)

    def add(self, name: str, n: int = 1) -> None:
        self.values[name] = self.values.get(name, 0) + n


class ControlProcess:
    """The controller's I/O: bus slots and queues, the MSP client, the black box."""

    def __init__(
        self,
        cfg: Config,
        fc_url: str,
        *,
        blackbox_dir: str | Path | None = None,
        quiet: bool = False,
        log: Any = None,
    ) -> None:
        from loadcam.bus.session import open_bus
        from loadcam.msp.client import MspClient

        self.cfg = cfg
        self.step_cfg = StepConfig.from_config(cfg)
        self.quiet = quiet
        self._log = log or sys.stderr
        self.counters = _Counters()
        self.last_error = ""
        self.last_event = ""
        self._stop = False
        self.bus = open_bus(cfg)
        b = self.bus
        self.pose_slot = b.latest("vehicle/pose")
        self.load_slot = b.latest("load")
        self.manual_slot = b.latest("control/manual")
        self.queues = {
            t: b.queue(t, maxsize=32)
            for t in ("control/mode", "control/setpoint", "control/trajectory", "control/arm")
        }
        self.fc = MspClient(
            fc_url, timeout_s=cfg.fc.timeout_s, retries=cfg.fc.retries, rcmap=cfg.control.rcmap
        )
        self.fc_url = fc_url
        self.blackbox = (
            BlackBox(
                blackbox_dir,
                max_bytes=cfg.blackbox.max_bytes,
                flush_s=cfg.blackbox.flush_s,
                keep_files=cfg.blackbox.keep_files,
            )
            if blackbox_dir
            else None
        )
        self.state: ControllerState = initial_state(self.step_cfg)
        self.attitude: Attitude | None = None
        self.attitude_ns = 0
        self._seen: dict[str, int] = {}
        self._pose: inp.PoseSample | None = None
        self._load: inp.LoadSample | None = None
        self._manual: inp.PilotInput | None = None
        self._gps_origin: tuple[float, float, float] | None = None
        self._next_msp_pose = 0
        self._gimbal_state: Any = None
        self.link_ok = self.fc.link_state == "up"
        self.loops = 0
        self.overruns = 0
        self.pacer: Any = None  # loadcam.msp.pacing.LinkPacer while run() runs
        self.fc_armed: bool | None = None
        self.fc_arming_disabled: list[str] | None = None
        self._next_fc_status = 0

    def request_stop(self) -> None:
        self._stop = True

    def say(self, text: str) -> None:
        if not self.quiet:
            print(f"control: {text}", file=self._log, flush=True)

    # ---- inputs

    def _fresh(self, name: str, slot: Any) -> Any:
        """The slot's newest Received when it is new since the last look, else None."""
        item = slot.get_received()
        if item is None or self._seen.get(name) == item.t_rx_ns:
            return None
        self._seen[name] = item.t_rx_ns
        return item

    def _parse(self, parser: Any, *args: Any) -> Any:
        try:
            return parser(*args)
        except inp.InputError as exc:
            self.counters.add(exc.reason)
            self.last_error = str(exc)
            return None

    def read_inputs(self, now: int) -> Inputs:
        c = self.cfg.control
        item = self._fresh("pose", self.pose_slot)
        if c.pose_source == "bus" and item is not None and item.msg is not None:
            self._pose = self._parse(inp.parse_pose, item.msg, item.t_rx_ns) or self._pose
        elif c.pose_source == "msp" and now >= self._next_msp_pose:
            self._next_msp_pose = now + int(1e9 / MSP_POSE_HZ)
            self._pose = self._msp_pose(now) or self._pose
        item = self._fresh("load", self.load_slot)
        if item is not None and item.msg is not None:
            self._load = self._parse(inp.parse_load, item.msg, item.t_rx_ns) or self._load
        pilot = self._pilot(now)
        commands: list[tuple[int, inp.Command]] = []
        for topic, q in self.queues.items():
            for rec in q.drain():
                if rec.msg is None:
                    continue
                cmd = self._parse(inp.COMMAND_PARSERS[topic], rec.msg)
                if cmd is not None:
                    commands.append((rec.t_rx_ns, cmd))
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
        from loadcam.msp.errors import MspError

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
        from loadcam.msp.errors import MspError

        if self.cfg.control.manual_source == "bus":
            item = self._fresh("manual", self.manual_slot)
            if item is not None and item.msg is not None:
                self._manual = self._parse(inp.parse_manual, item.msg, item.t_rx_ns) or self._manual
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
        """Outdoors: NED from MSP_RAW_GPS (flat earth around the first fix) and
        MSP_ALTITUDE (the FC's baro/GPS estimate), yaw from MSP_ATTITUDE."""
        from loadcam.msp.errors import MspError

        if not self.link_ok:
            return None
        try:
            from loadcam.msp.messages import Altitude, Cmd, RawGps

            # One MSP_MULTIPLE_MSP request where the FC has it: one serial-task run, not two.
            got = self.fc.read_many((Cmd.RAW_GPS, Cmd.ALTITUDE))
            gps, alt = RawGps.decode(got[Cmd.RAW_GPS]), Altitude.decode(got[Cmd.ALTITUDE])
        except MspError as exc:
            self.counters.add("msp_pose_failed")
            self.last_error = f"MSP pose: {exc}"
            return None
        if not gps.fix or gps.num_sat < 5:
            self.counters.add("gps_no_fix")
            return None
        lat, lon, h = math.radians(gps.lat_deg), math.radians(gps.lon_deg), alt.altitude_m
        if self._gps_origin is None:
            self._gps_origin = (lat, lon, h)
            self.say(f"GPS origin {gps.lat_deg:.7f}, {gps.lon_deg:.7f}, {h:.1f} m")
        lat0, lon0, h0 = self._gps_origin
        pos = (
            (lat - lat0) * EARTH_RADIUS_M,
            (lon - lon0) * EARTH_RADIUS_M * math.cos(lat0),
            -(h - h0),
        )
        v, course = gps.ground_speed_m_s, gps.ground_course_rad
        vel = (v * math.cos(course), v * math.sin(course), -alt.vario_m_s)
        yaw = self.attitude.yaw if self.attitude else 0.0
        return inp.PoseSample(pos, vel, yaw, now)

    # ---- outputs

    def rc_command(self, out: Outputs, dt: float) -> Any:
        from loadcam.gimbal import servo
        from loadcam.msp.messages import RcCommand

        channels = dict(out.aux)
        if self.cfg.mount.gimbal == "servo" and self.attitude is not None:
            if self._gimbal_state is None:
                self._gimbal_state = servo.GimbalState()
            self._gimbal_state, g = servo.step(
                self._gimbal_state, self.attitude, self.cfg.mount, dt
            )
            channels[self.cfg.mount.servo.roll_channel] = g.servo_us[0]
            channels[self.cfg.mount.servo.pitch_channel] = g.servo_us[1]
        top = max(channels) if channels else 4
        aux = tuple(channels.get(ch, 1000) for ch in range(5, top + 1))
        s = out.sticks
        return RcCommand(s.roll_us, s.pitch_us, s.yaw_us, s.throttle_us, aux)

    def send(self, rc: Any, now: int) -> None:
        from loadcam.msp.errors import MspError
        from loadcam.msp.messages import attitude_from_msp

        was_ok = self.link_ok
        try:
            msg = self.fc.cycle(rc)
        except MspError as exc:
            self.counters.add("msp_cycle_failed")
            self.last_error = f"MSP: {exc}"
            if was_ok:
                self.say(f"FC link lost: {exc}; retrying")
            self.link_ok = False
            return
        self.link_ok = True
        if not was_ok:
            self.say(f"FC link up ({self.fc_url})")
        self.attitude = attitude_from_msp(msg)
        self.attitude_ns = now
        self._publish(
            "vehicle/attitude",
            schema.VehicleAttitude(
                roll_rad=self.attitude.roll,
                pitch_rad=self.attitude.pitch,
                yaw_rad=self.attitude.yaw,
            ),
        )

    def _publish(self, topic: str, fields: schema.Message) -> None:
        """Publish, counting (not raising) a message the bus refuses, so the loop goes on."""
        import zenoh

        from loadcam.bus.session import BusError

        try:
            self.bus.publish(topic, fields)
        except (topics.MessageError, BusError, zenoh.ZError) as exc:
            self.counters.add(f"publish_failed_{topic.replace('/', '_')}")
            self.last_error = f"publish {topic}: {exc}"

    def publish_state(self, out: Outputs) -> None:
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
        self._publish(
            "control/state",
            schema.ControlState(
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
            ),
        )

    def publish_status(self, fps: float, overruns: int) -> None:
        self._publish(
            "status",
            schema.Status(
                process="control",
                state=("running" if self.link_ok else "fc_link_down")
                if not self._stop
                else "stopping",
                fps=round(fps, 2),
                counters={
                    **self.counters.values,
                    "loops": self.loops,
                    "overruns": overruns,
                    "msp": self.fc.counters,
                    "bus": self.bus.counters.snapshot(),
                },
                last_error=self.last_error,
                overruns=overruns,
                rate_hz=round(self.pacer.rate_hz, 1) if self.pacer else None,
                rate_hz_configured=self.cfg.control.rate_hz,
                paced_by_link=self.pacer.text() if self.pacer and self.pacer.limited else None,
                link_state=self.fc.link_state,
                mode=Mode(self.state.mode),
                armed=self.state.armed,
                fc_armed=self.fc_armed,
                fc_arming_disabled=self.fc_arming_disabled,
                last_event=self.last_event,
            ),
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

    # ---- the loop

    def run(self, duration_s: float | None = None) -> None:
        from loadcam.msp.pacing import LinkPacer

        c = self.cfg.control
        keeper = RateKeeper(c.rate_hz)
        # The loop follows what the MSP link delivers instead of overrunning it (pacing.py).
        self.pacer = pacer = LinkPacer(c.rate_hz)
        overruns_before = 0
        start = now_ns()
        end = None if duration_s is None else start + int(duration_s * 1e9)
        state_period = int(1e9 / c.state_hz)
        status_period = int(1e9 / self.cfg.bus.status_hz)
        next_state = next_status = start
        next_progress = start + int(PROGRESS_S * 1e9)
        fps_t, fps_n, fps = start, 0, 0.0
        last = start
        self.say(
            f"running at {c.rate_hz:g} Hz, FC {self.fc_url}, vehicle {self.cfg.vehicle.id}, "
            f"mode {self.state.mode} (disarmed)"
            + (f", black box {self.blackbox.path}" if self.blackbox else "")
        )
        if self.step_cfg.estimate is not None:
            self.say(self.step_cfg.estimate.describe())
        watchdog.ready(f"loadcam control {self.cfg.vehicle.id}: {c.rate_hz:g} Hz, FC {self.fc_url}")
        try:
            while not self._stop and (end is None or now_ns() < end):
                now = now_ns()
                dt = (now - last) / 1e9
                last = now
                self.read_fc_status(now)
                inputs = self.read_inputs(now)
                self.state, out = controller_step(self.state, inputs, self.step_cfg, now)
                for reason in out.rejects:
                    self.counters.add(reason)
                for e in out.events:
                    self.last_event = f"{e.kind} {e.old} -> {e.new} ({e.cause})"
                    self.say(self.last_event)
                self.send(self.rc_command(out, dt), now)
                t_sent = now_ns()
                if self.link_ok and pacer.update((t_sent - now) / 1e9, t_sent / 1e9):
                    overruns_before += keeper.overruns
                    keeper = RateKeeper(pacer.rate_hz)
                    self.say(f"loop {pacer.text()}")
                self.overruns = overruns_before + keeper.overruns
                self.loops += 1
                fps_n += 1
                if now - fps_t >= 1_000_000_000:
                    fps, fps_t, fps_n = fps_n * 1e9 / (now - fps_t), now, 0
                if now >= next_state or out.events:
                    self.publish_state(out)
                    next_state = now + state_period
                if now >= next_status:
                    self.publish_status(fps, self.overruns)
                    next_status = now + status_period
                if now >= next_progress:
                    next_progress = now + int(PROGRESS_S * 1e9)
                    line = (
                        f"mode {out.mode}{' ARMED' if out.armed else ''}, {fps:.0f} Hz "
                        f"({pacer.text()}), overruns "
                        f"{self.overruns}, FC {self.fc.link_state}, flags "
                        f"{','.join(out.flags) or '-'}"
                    )
                    self.say(f"{(now - start) / 1e9:.0f} s: {line}")
                    watchdog.status(line)
                self.log_row(out, now)
                watchdog.notify_alive()  # a stalled loop stops these and gets restarted
                keeper.keep_time()
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        """A neutral, disarmed frame (sticks centred, throttle low, arm off), then close."""
        from loadcam.msp.errors import MspError
        from loadcam.msp.messages import RcCommand

        watchdog.stopping("loadcam control: disarming and closing the FC link")
        c = self.cfg.control
        channels = {c.arm_channel: int(c.disarm_us)}
        aux = tuple(channels.get(ch, 1000) for ch in range(5, max(channels) + 1))
        safe = RcCommand(1500, 1500, 1500, int(c.min_throttle_us), aux)
        sent = 0
        for _ in range(SHUTDOWN_FRAMES):
            try:
                self.fc.set_raw_rc(safe)
                sent += 1
            except MspError as exc:
                self.last_error = f"MSP at shutdown: {exc}"
            time.sleep(0.01)
        self.say(f"stopped after {self.loops} loops; sent {sent} disarm frame(s)")
        self.publish_status(0.0, 0)
        self.fc.close()
        if self.blackbox is not None:
            self.blackbox.close()
        self.bus.close()
