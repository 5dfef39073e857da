"""A simulated flight controller: a real MSP peer (TCP or pty, or in-process) that answers
from a vehicle state it is handed and behaves as Betaflight does where loadcam relies on it.

Behaviour (Betaflight 4.x defaults; see docs/fc-setup.md for the sources):

* RC comes only from MSP_SET_RAW_RC (``receiver = MSP``), mapped through ``rcmap``;
  channels a frame does not carry read back as 0 (``rxMspFrameReceive``).
* RX signal is lost ``rx_loss_s`` (0.15 s) after the last valid SET_RAW_RC: flag RXLOSS,
  failsafe stage 1 — sticks centred, throttle low (``rxfail`` AUTO), AUX held.
* ``failsafe_delay_s`` (1.5 s) after the last frame: stage 2 (procedure DROP) — FAILSAFE
  flag, disarm, motors stop. Failsafe ends after ``recovery_s`` (0.5 s) of good RX.
* Arming only through the ARM switch (AUX ``arm_aux`` above ``arm_threshold_us``), with
  throttle below ``throttle_arm_max_us`` and the vehicle within ``max_tilt_deg`` of level.
  Each refusal is a Betaflight arming-disable flag in MSP_STATUS (THROTTLE, ANGLE, RXLOSS,
  FAILSAFE); a switch already on while arming is refused latches the ARM-switch flag
  (the last bit: ARMSWITCH up to 4.5, ARM_SWITCH since) until it is turned off, so a quad
  never arms by surprise when the last blocker clears. Flag bits and MSP_RAW_IMU units
  follow the emulated release (``api_version``, see :mod:`loadcam.msp.firmware`).

Times come from ``clock`` (seconds, monotonic; the simulator may hand in its sim clock);
the state is evaluated whenever it is read or a frame arrives, so no thread is needed for
the rules. ``serve_tcp`` / ``serve_pty`` run small server threads for real byte links;
:class:`SimTransport` is the in-process link, and importing this module registers the
``sim`` URL scheme with :mod:`loadcam.msp.transport`. ``python -m loadcam.sim.fc --tcp
PORT [--pty LINK]`` runs a standalone one to point ``loadcam fc-info`` or ``loadcam
control`` at.
"""

from __future__ import annotations

import collections
import contextlib
import math
import numbers
import os
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from loadcam.msp.codec import Direction, MspFrame, MspParser, encode_frame
from loadcam.msp.errors import MspLinkDown, MspUrlError
from loadcam.msp.firmware import GYRO_SCALE_2000DPS, arming_flag_bit, arming_flag_table
from loadcam.msp.messages import (
    MAX_RC_CHANNELS,
    Altitude,
    Analog,
    ApiVersion,
    Cmd,
    FcVariant,
    FcVersion,
    Motor,
    RawGps,
    RawImu,
    Rc,
    RcCommand,
    Status,
    msp_from_attitude,
    parse_rcmap,
)
from loadcam.msp.transport import LinkUrl, Scheme, open_pty_pair, register_scheme
from loadcam.types import Attitude

RX_VALID_MIN_US = 885  # Betaflight rx_min_usec: pulses outside are invalid
RX_VALID_MAX_US = 2115  # Betaflight rx_max_usec
MOTOR_STOP_US = 1000
MOTOR_IDLE_US = 1040
NUM_MOTORS = 4


@dataclass(frozen=True)
class VehicleState:
    """What the simulated FC reports; set by whoever owns the vehicle model."""

    attitude: Attitude = field(default_factory=Attitude)
    altitude_m: float = 0.0
    vario_m_s: float = 0.0
    lat_deg: float = 55.8721  # Glasgow
    lon_deg: float = -4.2892
    gps_alt_m: float = 40.0
    ground_speed_m_s: float = 0.0
    ground_course_rad: float = 0.0
    num_sat: int = 12
    gps_fix: bool = True
    vbat_v: float = 16.4
    current_a: float = 0.0
    mah_drawn: int = 0
    rssi: int = 1023
    gyro_deg_s: tuple[int, int, int] = (0, 0, 0)


@dataclass(frozen=True)
class SimFcState:
    """The flight controller's state at time ``t_s``, for the vehicle model.

    ``rc_us`` is what the FC flies on, in internal order (roll, pitch, yaw, throttle,
    aux…, 18 channels): the last frame through rcmap with unsent channels 0, replaced by
    the failsafe values while RX is lost. ``motors_us`` are the (crude, unmixed) outputs.
    """

    t_s: float
    armed: bool
    failsafe: bool
    rx_ok: bool
    arming_disable_flags: int
    rc_us: tuple[int, ...]
    motors_us: tuple[int, ...]
    last_frame_age_s: float | None
    frames_rx: int
    flag_table: tuple[str, ...] = ()

    @property
    def arming_disable_names(self) -> list[str]:
        """The set flags, named as the emulated firmware release names them."""
        t = self.flag_table
        return [
            t[i] if i < len(t) else f"BIT{i}"
            for i in range(32)
            if self.arming_disable_flags >> i & 1
        ]

    @property
    def throttle_us(self) -> int:
        return self.rc_us[3]


class SimFlightController:
    """See the module docstring. All public methods are thread-safe."""

    def __init__(
        self,
        rcmap: str = "AETR",
        clock: Callable[[], float] = time.monotonic,
        *,
        arm_aux: int = 1,
        arm_threshold_us: int = 1700,
        throttle_arm_max_us: int = 1050,
        max_tilt_deg: float = 25.0,
        rx_loss_s: float = 0.15,
        failsafe_delay_s: float = 1.5,
        recovery_s: float = 0.5,
        variant: str = "BTFL",
        fc_version: tuple[int, int, int] = (4, 5, 1),
        api_version: tuple[int, int] = (1, 46),
        msp_rate_hz: float = 0.0,
        angle_limit_deg: int = 30,
        yaw_rate_deg_s: int = 180,
    ) -> None:
        self._where = parse_rcmap(rcmap)
        if not 1 <= arm_aux <= MAX_RC_CHANNELS - 4:
            raise ValueError(f"arm_aux must be 1..{MAX_RC_CHANNELS - 4}, got {arm_aux}")
        self.rcmap = rcmap
        self._clock = clock
        self.arm_aux = arm_aux
        self.arm_threshold_us = arm_threshold_us
        self.throttle_arm_max_us = throttle_arm_max_us
        self.max_tilt_deg = max_tilt_deg
        self.rx_loss_s = rx_loss_s
        self.failsafe_delay_s = failsafe_delay_s
        self.recovery_s = recovery_s
        self.variant = FcVariant(variant)
        self.fc_version = FcVersion(*fc_version)
        self.api_version = ApiVersion(0, *api_version)
        if not (msp_rate_hz == 0.0 or 1.0 <= msp_rate_hz <= 10000.0):
            raise ValueError(f"msp_rate_hz must be 0 (unlimited) or 1..10000, got {msp_rate_hz}")
        self.msp_rate_hz = float(msp_rate_hz)
        # The settings docs/fc-setup.md asks for, as MSP reports them (loadcam doctor reads
        # them: loadcam/msp/fcsettings.py): RX_MSP, ARM and ANGLE on the arm AUX channel,
        # angle_limit, linear ACTUAL rates, serial_update_rate_hz.
        self.angle_limit_deg = angle_limit_deg
        self.yaw_rate_deg_s = yaw_rate_deg_s
        # The arming-disable table of the emulated release (bit positions move between them).
        self.flag_table = arming_flag_table(api_version)
        self._bit = {
            name: arming_flag_bit(name, api_version)
            for name in ("RXLOSS", "FAILSAFE", "THROTTLE", "ANGLE", "ARM_SWITCH")
        }
        # MSP_RAW_IMU accelerometer counts per g: Betaflight 4.5+ (API 1.46) sends the
        # sensor's own counts (2048 per g on a ±16 g IMU), older releases 512 per g.
        self.acc_counts_per_g = 2048 if api_version >= (1, 46) else 512
        self._lock = threading.RLock()
        self._vehicle = VehicleState()
        self._raw: tuple[int, ...] = (0,) * MAX_RC_CHANNELS  # internal order, as received
        self._last_rc: RcCommand | None = None
        self._last_frame_t: float | None = None
        self._rx_good_since: float | None = None
        self._armed = False
        self._failsafe = False
        self._arm_switch_latched = False
        self._flags = 0
        self._t = clock()
        self.counters: dict[str, int] = {
            "frames_rx": 0,
            "rc_frames": 0,
            "rc_invalid": 0,
            "unknown_commands": 0,
            "connections": 0,
            "arms": 0,
            "disarms": 0,
            "failsafes": 0,
            "msp_deferred": 0,
        }
        self._servers: list[_Server] = []
        self._update()

    # ------------------------------------------------------------------ vehicle side

    def set_vehicle_state(self, **fields: object) -> None:
        """Replace some fields of the reported :class:`VehicleState` (attitude as a loadcam
        :class:`Attitude`, altitude_m, vario_m_s, lat_deg, lon_deg, gps_alt_m, …)."""
        unknown = set(fields) - set(VehicleState.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown vehicle state field(s): {', '.join(sorted(unknown))}")
        for name, value in fields.items():
            if name == "attitude":
                if not isinstance(value, Attitude):
                    raise ValueError(
                        f"attitude must be a loadcam Attitude, got {type(value).__name__}"
                    )
            elif name == "gps_fix":
                fields[name] = bool(value)
            elif name == "gyro_deg_s":
                if not (isinstance(value, tuple | list) and len(value) == 3):
                    raise ValueError(f"gyro_deg_s must be three integers, got {value!r}")
                fields[name] = tuple(int(v) for v in value)
            elif isinstance(VehicleState.__dataclass_fields__[name].default, int):
                if not isinstance(value, numbers.Integral) or isinstance(value, bool):
                    raise ValueError(f"{name} must be an integer, got {value!r}")
                fields[name] = int(value)
            else:
                if not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
                    raise ValueError(f"{name} must be a finite number, got {value!r}")
                fields[name] = float(value)
        with self._lock:
            self._vehicle = VehicleState(**{**self._vehicle.__dict__, **fields})  # type: ignore[arg-type]
            self._update()

    def vehicle_state(self) -> VehicleState:
        with self._lock:
            return self._vehicle

    def last_rc(self) -> RcCommand | None:
        """The last valid SET_RAW_RC frame in internal order (after rcmap), or None if none
        arrived yet or it carried a stick outside 1000..2000 µs."""
        with self._lock:
            return self._last_rc

    @property
    def armed(self) -> bool:
        return self.state().armed

    @property
    def failsafe(self) -> bool:
        return self.state().failsafe

    @property
    def rx_ok(self) -> bool:
        return self.state().rx_ok

    def state(self) -> SimFcState:
        with self._lock:
            self._update()
            age = None if self._last_frame_t is None else self._t - self._last_frame_t
            rc = self._effective_rc()
            return SimFcState(
                t_s=self._t,
                armed=self._armed,
                failsafe=self._failsafe,
                rx_ok=self._rx_ok(),
                arming_disable_flags=self._flags,
                rc_us=rc,
                motors_us=self._motors(rc),
                last_frame_age_s=age,
                frames_rx=self.counters["rc_frames"],
                flag_table=self.flag_table,
            )

    # ------------------------------------------------------------------ rules

    def _rx_ok(self) -> bool:
        return self._last_frame_t is not None and self._t - self._last_frame_t < self.rx_loss_s

    def _effective_rc(self) -> tuple[int, ...]:
        if self._rx_ok():
            return self._raw
        # Failsafe stage 1/2 values (rxfail AUTO): sticks centred, throttle low, aux held.
        return (1500, 1500, 1500, MOTOR_STOP_US, *self._raw[4:])

    def _motors(self, rc: tuple[int, ...]) -> tuple[int, ...]:
        if not self._armed:
            return (MOTOR_STOP_US,) * NUM_MOTORS + (0,) * 4
        out = max(MOTOR_IDLE_US, min(2000, rc[3]))
        return (out,) * NUM_MOTORS + (0,) * 4

    def _tilt_deg(self) -> float:
        a = self._vehicle.attitude
        c = max(-1.0, min(1.0, math.cos(a.roll) * math.cos(a.pitch)))
        return math.degrees(math.acos(c))

    def _update(self) -> None:
        """Advance the rules to now."""
        self._t = self._clock()
        t = self._t
        rx_ok = self._rx_ok()
        if rx_ok:
            if self._rx_good_since is None:
                self._rx_good_since = t
        else:
            self._rx_good_since = None
        lost_for = math.inf if self._last_frame_t is None else t - self._last_frame_t
        if (
            not self._failsafe
            and self._last_frame_t is not None
            and lost_for >= self.failsafe_delay_s
        ):
            self._failsafe = True
            self.counters["failsafes"] += 1
        if (
            self._failsafe
            and rx_ok
            and self._rx_good_since is not None
            and t - self._rx_good_since >= self.recovery_s
        ):
            self._failsafe = False
        rc = self._effective_rc()
        switch_on = rc[3 + self.arm_aux] > self.arm_threshold_us
        if self._armed and (self._failsafe or not switch_on):
            self._armed = False
            self.counters["disarms"] += 1
        flags = 0
        if self._last_frame_t is None or not rx_ok:
            flags |= self._bit["RXLOSS"]
        if self._failsafe:
            flags |= self._bit["FAILSAFE"]
        if not self._armed:
            if rc[3] >= self.throttle_arm_max_us or rc[3] < RX_VALID_MIN_US:
                flags |= self._bit["THROTTLE"]
            if self._tilt_deg() > self.max_tilt_deg:
                flags |= self._bit["ANGLE"]
        if not switch_on:
            self._arm_switch_latched = False
        elif not self._armed and (flags or self._arm_switch_latched):
            self._arm_switch_latched = True
        if self._arm_switch_latched:
            flags |= self._bit["ARM_SWITCH"]
        if not self._armed and switch_on and not flags:
            self._armed = True
            self.counters["arms"] += 1
        self._flags = flags

    def _rc_frame(self, channels: tuple[int, ...]) -> None:
        """A SET_RAW_RC frame in raw channel order."""
        raw = list(channels) + [0] * (MAX_RC_CHANNELS - len(channels))
        internal = [raw[self._where[i]] for i in range(4)] + raw[4:MAX_RC_CHANNELS]
        sent = internal[: max(4, len(channels))]
        self.counters["rc_frames"] += 1
        if any(not RX_VALID_MIN_US <= v <= RX_VALID_MAX_US for v in sent):
            # Invalid pulses: Betaflight does not count such a frame as signal.
            self.counters["rc_invalid"] += 1
            self._update()
            return
        self._update()
        self._raw = tuple(internal)
        self._last_frame_t = self._t
        try:
            self._last_rc = RcCommand(
                internal[0],
                internal[1],
                internal[2],
                internal[3],
                tuple(internal[4 : len(channels)]),
            )
        except ValueError:
            self._last_rc = None
        self._update()

    def count(self, name: str, n: int = 1) -> None:
        """Bump a counter (thread-safe; used by the server threads)."""
        with self._lock:
            self.counters[name] = self.counters.get(name, 0) + n

    # ------------------------------------------------------------------ MSP

    def session(self) -> _Session:
        """A protocol session (one per connection): ``feed(bytes) -> reply bytes``, and
        with ``msp_rate_hz`` set, ``poll()`` for the replies that fell due since."""
        return _Session(self)

    def handle_frame(self, frame: MspFrame) -> MspFrame | None:
        """The reply to one request frame (None for frames that are not requests)."""
        if frame.direction is not Direction.REQUEST:
            return None
        with self._lock:
            self.counters["frames_rx"] += 1
            payload = self._answer(frame.command, frame.payload)
        if payload is None:
            return MspFrame(
                frame.version, Direction.ERROR, frame.command, b"", frame.flags, frame.tunnelled
            )
        return MspFrame(
            frame.version, Direction.REPLY, frame.command, payload, frame.flags, frame.tunnelled
        )

    def _answer(self, command: int, payload: bytes) -> bytes | None:
        v = self._vehicle
        if command == Cmd.SET_RAW_RC:
            n = len(payload) // 2
            if n > MAX_RC_CHANNELS:
                return None  # Betaflight: MSP_RESULT_ERROR for more than 18 channels
            self._rc_frame(struct.unpack_from(f"<{n}H", payload, 0))
            return b""
        self._update()
        if command == Cmd.MULTIPLE_MSP:
            # Betaflight answers u8 size + reply per read command, refusing the whole request
            # when any of them is refused (``msp.c`` case MSP_MULTIPLE_MSP).
            if not payload:
                return None
            out = bytearray()
            for c in payload:
                one = None if c in (Cmd.MULTIPLE_MSP, Cmd.SET_RAW_RC) else self._answer(c, b"")
                if one is None or len(one) > 255:
                    return None
                out += bytes((len(one),)) + one
            return bytes(out)
        settings = self._settings_answer(command, payload)
        if settings is not None:
            return settings
        if command == Cmd.API_VERSION:
            return self.api_version.encode()
        if command == Cmd.FC_VARIANT:
            return self.variant.encode()
        if command == Cmd.FC_VERSION:
            return self.fc_version.encode()
        if command in (Cmd.STATUS, Cmd.STATUS_EX):
            sensors = 1 | 2 | 32 | (8 if v.gps_fix else 0)  # acc, baro, gyro, gps
            status = Status(
                cycle_time_us=125,
                i2c_errors=0,
                sensors=sensors,
                flight_mode_flags=1 if self._armed else 0,
                pid_profile=0,
                system_load_pct=12,
                arming_disable_flags=self._flags,
                reboot_required=False,
                cpu_temp_c=40,
                arming_disable_count=len(self.flag_table),
            )
            return status.encode(ex=command == Cmd.STATUS_EX)
        if command == Cmd.ATTITUDE:
            return msp_from_attitude(v.attitude).encode()
        if command == Cmd.ALTITUDE:
            return Altitude(_i32(v.altitude_m * 100.0), _i16(v.vario_m_s * 100.0)).encode()
        if command == Cmd.RC:
            return Rc(self._effective_rc()).encode()
        if command == Cmd.MOTOR:
            return Motor(self._motors(self._effective_rc())).encode()
        if command == Cmd.RAW_GPS:
            course = round(math.degrees(v.ground_course_rad) * 10.0) % 3600
            return RawGps(
                fix=1 if v.gps_fix else 0,
                num_sat=max(0, min(255, v.num_sat)),
                lat_e7=round(v.lat_deg * 1e7),
                lon_e7=round(v.lon_deg * 1e7),
                alt_m=max(0, min(65535, round(v.gps_alt_m))),
                ground_speed_cm_s=max(0, min(65535, round(v.ground_speed_m_s * 100.0))),
                ground_course_decideg=course,
                hdop_centi=90,
            ).encode()
        if command == Cmd.ANALOG:
            return Analog(
                vbat_decivolt=max(0, min(255, round(v.vbat_v * 10.0))),
                mah_drawn=max(0, min(65535, v.mah_drawn)),
                rssi=max(0, min(1023, v.rssi)),
                amperage_centiamp=_i16(v.current_a * 100.0),
                vbat_centivolt=max(0, min(65535, round(v.vbat_v * 100.0))),
            ).encode()
        if command == Cmd.RAW_IMU:
            g = self._gravity_body()
            k = self.acc_counts_per_g
            acc = (_i16(g[0] * k), _i16(g[1] * k), _i16(g[2] * k))
            gyro = tuple(_i16(w / GYRO_SCALE_2000DPS) for w in v.gyro_deg_s)
            return RawImu(acc, (gyro[0], gyro[1], gyro[2]), (0, 0, 0)).encode()
        self.counters["unknown_commands"] += 1
        return None

    def _settings_answer(self, command: int, payload: bytes) -> bytes | None:
        """MSP_FEATURE_CONFIG, MODE_RANGES, PID_ADVANCED, RC_TUNING and MSP2_CLI_SETTING in
        Betaflight's layouts (``msp.c``), for an FC set up as docs/fc-setup.md says."""
        if command == 36:
            return struct.pack("<I", 1 << 14)  # feature RX_MSP
        if command == 34:
            aux = self.arm_aux - 1
            slots = bytes((0, aux, 32, 48, 1, aux, 0, 48))  # ARM 1700..2100, ANGLE 900..2100
            return slots + bytes(4 * 18)
        if command == 94:
            return bytes(17) + bytes((max(0, min(255, self.angle_limit_deg)),)) + bytes(25)
        if command == 111:
            yaw = max(1, min(255, round(self.yaw_rate_deg_s / 10)))
            head = bytes((20, 0, 20, 20, yaw, 0, 50, 0, 0, 0, 0, yaw, 20, 0, 0, 100))
            return head + struct.pack("<3H", 1998, 1998, 1998) + bytes((3, 50))  # ACTUAL
        if command == 0x3010:
            name = payload.split(b"\0", 1)[0].decode("ascii", "replace")
            rate = round(self.msp_rate_hz) if self.msp_rate_hz else 1000
            values = {"serial_update_rate_hz": rate, "angle_limit": self.angle_limit_deg}
            if name not in values:
                return None
            return f"{name} = {values[name]}".encode()
        return None

    def _gravity_body(self) -> tuple[float, float, float]:
        """Specific force in g, body FRD, for a vehicle at rest (what an accelerometer reads,
        with Betaflight's sign: +1 g on z when level)."""
        a = self._vehicle.attitude
        sr, cr, sp, cp = math.sin(a.roll), math.cos(a.roll), math.sin(a.pitch), math.cos(a.pitch)
        return (-sp, sr * cp, cr * cp)

    # ------------------------------------------------------------------ servers

    def serve_tcp(self, host: str = "127.0.0.1", port: int = 0) -> int:
        """Serve MSP on TCP (one thread per connection, any number of sequential or
        concurrent clients); returns the bound port."""
        server = _TcpServer(self, host, port)
        with self._lock:
            self._servers.append(server)
        return server.port

    def serve_pty(self, link_path: str | None = None) -> str:
        """Serve MSP on a new pseudo-terminal; returns the slave path to open with
        ``serial://PATH``. With ``link_path``, a symlink there points at the slave, so a
        client can reconnect to the same path after :meth:`close_pty` and a new serve."""
        server = _PtyServer(self, link_path)
        with self._lock:
            self._servers.append(server)
        return server.path

    def close_pty(self) -> None:
        """Close every pty (the client sees an I/O error, as when a USB FC is unplugged)."""
        self._close_servers(_PtyServer)

    def drop_clients(self) -> None:
        """Reset every TCP client connection (the listener stays, so clients can reconnect)."""
        with self._lock:
            servers = [s for s in self._servers if isinstance(s, _TcpServer)]
        for s in servers:
            s.drop_clients()

    def _close_servers(self, kind: type | None = None) -> None:
        with self._lock:
            doomed = [s for s in self._servers if kind is None or isinstance(s, kind)]
            self._servers = [s for s in self._servers if s not in doomed]
        for s in doomed:
            s.close()

    def close(self) -> None:
        """Stop every server thread and close every socket and pty."""
        self._close_servers()

    def __enter__(self) -> SimFlightController:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _i16(v: float) -> int:
    return max(-32768, min(32767, round(v)))


def _i32(v: float) -> int:
    return max(-(2**31), min(2**31 - 1, round(v)))


class _Session:
    """One connection's parser and reply encoder.

    With ``fc.msp_rate_hz`` = 0 every complete request is answered at once. Otherwise it
    behaves as Betaflight's serial task (``src/main/msp/msp_serial.c``
    ``mspSerialProcess``): the task runs at ``serial_update_rate_hz`` on the FC's clock
    (ticks at whole multiples of the period) and each run handles **at most one** MSP
    command; further requests wait in the port's buffer for later runs. A SET_RAW_RC
    takes effect at the run that handles it, so queued RC is late RC."""

    def __init__(self, fc: SimFlightController) -> None:
        self.fc = fc
        self.parser = MspParser()
        self.rate_hz = fc.msp_rate_hz
        self._pending: collections.deque[MspFrame] = collections.deque()
        self._next_tick = -math.inf

    def _answer(self, frame: MspFrame) -> bytes:
        reply = self.fc.handle_frame(frame)
        return encode_frame(reply) if reply is not None else b""

    def feed(self, data: bytes) -> bytes:
        frames = self.parser.feed(data)
        if not self.rate_hz:
            return b"".join(self._answer(f) for f in frames)
        if self._pending:
            self.fc.count("msp_deferred", len(frames))
        elif len(frames) > 1:
            self.fc.count("msp_deferred", len(frames) - 1)
        self._pending.extend(frames)
        return self.poll()

    def poll(self) -> bytes:
        """The replies to the requests whose serial-task run has come (one per run)."""
        if not self._pending:
            return b""
        period = 1.0 / self.rate_hz
        now = self.fc._clock()
        if self._next_tick < now - period:  # idle since: the next run is the next tick
            self._next_tick = math.ceil(now * self.rate_hz - 1e-6) / self.rate_hz
        out = bytearray()
        while self._pending and self._next_tick <= now + 1e-9:
            out += self._answer(self._pending.popleft())
            self._next_tick += period
        return bytes(out)

    def next_due_s(self) -> float | None:
        """Seconds until the next queued request is answered (None: nothing queued)."""
        if not self._pending:
            return None
        return max(0.0, self._next_tick - self.fc._clock())


class _Server:
    def close(self) -> None:
        raise NotImplementedError


class _TcpServer(_Server):
    def __init__(self, fc: SimFlightController, host: str, port: int) -> None:
        self.fc = fc
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind((host, port))
        self._listener.listen(4)
        self.port = int(self._listener.getsockname()[1])
        self._stop = threading.Event()
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(
            target=self._accept_loop, name=f"simfc-tcp-{self.port}", daemon=True
        )
        self._thread.start()

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._listener], [], [], 0.1)
                if not ready:
                    continue
                conn, _ = self._listener.accept()
            except OSError:
                if self._stop.is_set():
                    return
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._conns.append(conn)
            self.fc.count("connections")
            threading.Thread(
                target=self._serve, args=(conn,), name="simfc-tcp-conn", daemon=True
            ).start()

    def _serve(self, conn: socket.socket) -> None:
        session = self.fc.session()
        try:
            while not self._stop.is_set():
                due = session.next_due_s()
                ready, _, _ = select.select([conn], [], [], 0.1 if due is None else due)
                if not ready:
                    reply = session.poll()
                    if reply:
                        conn.sendall(reply)
                    continue
                data = conn.recv(65536)
                if not data:
                    break
                reply = session.feed(data)
                if reply:
                    conn.sendall(reply)
        except (OSError, ValueError):
            pass  # reset by the client, or closed by drop_clients() (fd -1)
        finally:
            with self._lock:
                if conn in self._conns:
                    self._conns.remove(conn)
            with contextlib.suppress(OSError):
                conn.close()

    def drop_clients(self) -> None:
        with self._lock:
            conns, self._conns = self._conns, []
        for conn in conns:
            with contextlib.suppress(OSError):
                conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                conn.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                conn.close()

    def close(self) -> None:
        self._stop.set()
        self.drop_clients()
        with contextlib.suppress(OSError):
            self._listener.close()
        self._thread.join(timeout=1.0)


class _PtyServer(_Server):
    def __init__(self, fc: SimFlightController, link_path: str | None) -> None:
        self.fc = fc
        self._master, self._slave, slave_path = open_pty_pair()
        self._link = link_path
        if link_path is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(link_path)
            os.symlink(slave_path, link_path)
        self.path = link_path or slave_path
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="simfc-pty", daemon=True)
        self._thread.start()
        fc.count("connections")

    def _serve(self) -> None:
        session = self.fc.session()
        master = self._master
        while not self._stop.is_set():
            try:
                due = session.next_due_s()
                ready, _, _ = select.select([master], [], [], 0.1 if due is None else due)
                data = os.read(master, 65536) if ready else b""
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            reply = session.feed(data) if data else session.poll()
            view = memoryview(reply)
            try:
                while view:
                    view = view[os.write(master, view) :]
            except OSError:
                continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self._link is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._link)


# --------------------------------------------------------------------------- in process


class SimTransport:
    """The in-process byte link to a :class:`SimFlightController`: each write is answered at
    once, or, with ``msp_rate_hz`` set, at the serial-task run that handles it.

    ``sleep(seconds)`` is how a read waits for a queued reply: the host's ``time.sleep`` for
    an FC on the host clock; an FC on a simulated clock hands in a sleep that advances that
    clock (:class:`FcClock`), so waiting costs no wall time and stays deterministic."""

    def __init__(
        self,
        fc: SimFlightController | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.fc = fc if fc is not None else SimFlightController()
        self.name = "sim"
        self._sleep = sleep
        self._session = self.fc.session()
        self._rx = bytearray()
        self._open = False

    def open(self) -> None:
        self._session = self.fc.session()
        self._rx.clear()
        self._open = True

    def close(self) -> None:
        self._open = False

    def write(self, data: bytes) -> None:
        if not self._open:
            raise MspLinkDown("sim link is closed")
        self._rx += self._session.feed(data)

    def read(self, timeout_s: float) -> bytes:
        if not self._open:
            raise MspLinkDown("sim link is closed")
        self._rx += self._session.poll()  # replies a rate-limited FC has released since
        if not self._rx:
            due = self._session.next_due_s()
            if due is None:  # nothing queued: no reply is coming
                if timeout_s > 0:
                    time.sleep(min(timeout_s, 0.01))
                return b""
            if timeout_s > 0:
                self._sleep(min(timeout_s, due))
                self._rx += self._session.poll()
            if not self._rx:
                return b""
        data = bytes(self._rx)
        self._rx.clear()
        return data


class FcClock:
    """A flight controller's clock that follows a simulated clock and that its in-process
    link may advance while it waits for the FC's serial task (``sleep``): it never runs
    behind the simulated clock and never goes back."""

    def __init__(self, sim_s: Callable[[], float]) -> None:
        self._sim_s = sim_s
        self._t = sim_s()

    def __call__(self) -> float:
        self._t = max(self._t, self._sim_s())
        return self._t

    def sleep(self, seconds: float) -> None:
        self._t = self() + max(0.0, seconds)


def _parse_sim(url: str) -> LinkUrl:
    if url.lower() not in ("sim", "sim://"):
        raise MspUrlError(f"the sim URL takes no path or options, got {url!r}")
    return LinkUrl("sim")


register_scheme(
    Scheme(
        "sim",
        "sim (an in-process simulated FC, level and still)",
        _parse_sim,
        lambda _link, _timeout_s: SimTransport(),
    )
)


def main(argv: list[str] | None = None) -> int:
    """``python -m loadcam.sim.fc --tcp PORT [--pty LINK]``: a standalone simulated FC to
    point ``loadcam fc-info`` or ``loadcam control`` at; runs until Ctrl-C or ``--seconds``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m loadcam.sim.fc", description=main.__doc__)
    parser.add_argument("--host", default="127.0.0.1", help="TCP address to listen on")
    parser.add_argument(
        "--tcp", type=int, metavar="PORT", help="serve MSP on this TCP port (0 = any)"
    )
    parser.add_argument("--pty", metavar="LINK", help="serve MSP on a pty, symlinked at LINK")
    parser.add_argument("--rcmap", default="AETR", help="the FC's channel map (default AETR)")
    parser.add_argument("--seconds", type=float, help="stop after this long")
    args = parser.parse_args(argv)
    if args.tcp is None and args.pty is None:
        print("simulated FC: give --tcp PORT and/or --pty LINK", file=sys.stderr)
        return 2
    try:
        fc = SimFlightController(rcmap=args.rcmap)
        if args.tcp is not None:
            port = fc.serve_tcp(args.host, args.tcp)
            print(f"simulated FC on tcp://{args.host}:{port}", flush=True)
        if args.pty is not None:
            print(f"simulated FC on serial://{fc.serve_pty(args.pty)}", flush=True)
    except (OSError, ValueError) as exc:
        print(f"simulated FC: {exc}", file=sys.stderr)
        return 2
    try:
        deadline = None if args.seconds is None else time.monotonic() + args.seconds
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        fc.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
