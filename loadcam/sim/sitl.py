"""Fly the real Betaflight firmware: its SITL (software-in-the-loop) build in the loop.

``loadcam sim --fc betaflight-sitl[:PATH]`` (``PATH`` or ``$LOADCAM_BETAFLIGHT_SITL`` names
a ``betaflight_SITL.elf`` you built yourself; loadcam ships none) starts the firmware in a
scratch folder with a generated configuration and closes the loop around it:

* the firmware's four motor outputs (UDP 127.0.0.1:9002, 4 float32, ``(µs - 1000) /
  1000``, one packet per FDM packet it receives) drive a rigid-body QUADX
  (:mod:`loadcam.sim.quadx`), with the load on its cable as in every other run;
* every physics step sends the vehicle's sensors to the firmware (UDP 9003, 144 bytes =
  18 little-endian doubles: timestamp s, gyro rad/s, acceleration m/s², orientation
  quaternion w x y z, velocity ENU m/s, position lon° lat° alt m, pressure;
  ``src/platform/SIMULATOR/target/SITL/target.h``, size check in ``sitl.c``);
* ``loadcam control`` talks to the firmware's MSP port (TCP 5761, UART1) exactly as to a
  board.

Facts this relies on, measured on Betaflight 2026.12.0-alpha SITL (MSP API 1.49) and
read in its source (docs/fc-setup.md has them all):

* gyro: the firmware reads ``(p0, -p1, p2)`` with p0 + roll right, p1 + nose **up**,
  p2 + nose **left**; from body FRD rates (p, q, r) send ``(p, q, -r)``;
* accelerometer: the firmware reads ``-value``; send ``-(specific force in body FLU)``
  (level: ``(0, 0, -9.80665)``); attitude comes from its own Mahony filter on gyro and
  accelerometer (``USE_IMU_CALC``), the quaternion only feeds a synthetic magnetometer;
* clock: firmware time runs at a rate set, packet by packet and unsmoothed, to
  ``Δtimestamp / Δarrival`` whenever 0 < Δtimestamp < 20 ms (``sitl.c``, ``simRate``).
  On a loaded host two packets sent 2 ms apart can arrive together, and the rate jumps
  to 100× or more: the firmware's timers race and it declares RX loss while RC flows
  (seen here: RXLOSS and NOT_DISARMED with RC every 34 ms or less). With Δtimestamp = 0
  the rate keeps its start value 1.0, so loadcam sends one **constant** timestamp and
  the firmware runs on the host's clock at 1×;
* ``--config FILE`` runs CLI lines, saves ``eeprom.bin`` in the working folder and exits;
  FDM reaching it meanwhile crashes it (:func:`configure_firmware` keeps it away);
* one TCP client at a time on 5761; the UDP ports are fixed, so one SITL per host.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import struct
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.msp.client import MspClient
from loadcam.msp.errors import MspError
from loadcam.msp.messages import RcCommand
from loadcam.sim import physics as ph
from loadcam.sim.quadx import QuadParams, QuadX

ENV_VAR = "LOADCAM_BETAFLIGHT_SITL"
MSP_PORT = 5761
MOTOR_PORT = 9002
FDM_PORT = 9003
FDM = struct.Struct("<d3d3d4d3d3dd")  # 144 bytes
MOTORS = struct.Struct("<4f")
HOME_LAT_DEG = 55.8721  # Glasgow
HOME_LON_DEG = -4.2892
EARTH_RADIUS_M = 6_371_000.0
ARMED_MOTOR_MIN = 0.01  # disarmed outputs are 0.0, armed idle 0.055 (dshot_idle_value 550)
BOOT_TIMEOUT_S = 15.0
BOOT_ATTEMPTS = 2  # firmware starts before giving up (a start that never answers MSP)
GRACE_STUCK_S = 8.0  # BOOTGRACE (5 s; clears 5.0-5.2 s after a start) still set: start again
GRACE_RESTARTS = 2
FDM_TIMESTAMP_S = 1.0  # constant on purpose: see the module docstring ("clock")


class SitlError(RuntimeError):
    """One line: why the firmware cannot be flown (missing binary, failed start...)."""


class _BootFailed(SitlError):
    """This start of the firmware process did not answer MSP (another start may)."""


def set_realtime(pid: int, priority: int) -> str:
    """Put process ``pid`` (0 = this one; threads it starts later inherit it) under
    SCHED_FIFO at ``priority``; 0 leaves it alone. Returns how it is scheduled now, for the
    report: ``SCHED_FIFO <p>``, or ``normal (<why>)`` when not permitted (no root or
    CAP_SYS_NICE, or an RT limit)."""
    if priority <= 0:
        return "normal (sim.sitl_rt_priority 0)"
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError) as exc:
        return f"normal (SCHED_FIFO refused: {exc})"
    return f"SCHED_FIFO {priority}"


def set_realtime_threads(pid: int, priority: int) -> str:
    """:func:`set_realtime` on every thread of ``pid`` (Linux: ``/proc/PID/task``)."""
    how = set_realtime(pid, priority)
    with contextlib.suppress(OSError):
        for tid in os.listdir(f"/proc/{pid}/task"):
            got = set_realtime(int(tid), priority)
            if not got.startswith("SCHED_FIFO"):
                how = got
    return how


def find_binary(spec: str | None) -> Path:
    """The SITL binary of ``betaflight-sitl[:PATH]`` or ``$LOADCAM_BETAFLIGHT_SITL``."""
    path = ""
    if spec and ":" in spec:
        path = spec.split(":", 1)[1]
    path = path or os.environ.get(ENV_VAR, "")
    if not path:
        raise SitlError(
            f"no Betaflight SITL binary: give --fc betaflight-sitl:PATH or set {ENV_VAR} "
            "(build Betaflight's SITL target yourself; loadcam ships no firmware)"
        )
    p = Path(path).expanduser()
    if not p.is_file() or not os.access(p, os.X_OK):
        raise SitlError(f"{p} is not an executable file ({ENV_VAR} / betaflight-sitl:PATH)")
    return p


def rates_value(deg_s: float) -> int:
    """ACTUAL rates store rates in 10 deg/s units (``rc.c`` applyActualRates)."""
    return max(1, min(255, round(deg_s / 10.0)))


def generated_cli(cfg: Any) -> list[str]:
    """The CLI lines loadcam flies the firmware with (docs/fc-setup.md explains each).

    * MSP is the receiver (``feature RX_MSP``; the SITL's default RX_UDP is switched off);
    * ARM on the channel loadcam arms with (``control.arm_channel``, 1700..2100 µs) and
      ANGLE on the same channel over its whole range (900..2100), so ANGLE is active
      whenever loadcam's frames arrive: loadcam's sticks mean angles only in ANGLE mode;
    * ``angle_limit`` = ``control.max_angle_deg`` (full stick = that angle);
    * rates type ACTUAL with centre rate = max rate and no expo, so the stick maps
      linearly: to the angle in ANGLE mode (the target follows the rates curve's shape,
      ``pid.c``), and to ``control.max_yaw_rate_deg_s`` on yaw;
    * ``serial_update_rate_hz = 1000``: the firmware answers one MSP command per run of
      its serial task (default 100 runs/s);
    * the PID profile of ``sim.airframe.pid_profile`` (``default`` keeps Betaflight's)."""
    c = cfg.control
    aux = c.arm_channel - 5
    air = cfg.sim.airframe
    lines = [
        "feature -RX_UDP",
        "feature RX_MSP",
        "feature -GPS",
        f"aux 0 0 {aux} 1700 2100 0 0",
        f"aux 1 1 {aux} 900 2100 0 0",
        "set serial_update_rate_hz = 1000",
        f"set angle_limit = {round(c.max_angle_deg)}",
        "set rates_type = ACTUAL",
        *(f"set {a}_rc_rate = {rates_value(air.roll_pitch_rate_deg_s)}" for a in ("roll", "pitch")),
        *(f"set {a}_srate = {rates_value(air.roll_pitch_rate_deg_s)}" for a in ("roll", "pitch")),
        f"set yaw_rc_rate = {rates_value(c.max_yaw_rate_deg_s)}",
        f"set yaw_srate = {rates_value(c.max_yaw_rate_deg_s)}",
        "set roll_expo = 0",
        "set pitch_expo = 0",
        "set yaw_expo = 0",
    ]
    lines += pid_profile_lines(air.pid_profile)
    return [*lines, "save"]


# PID profiles for the generated configuration. ``default`` keeps Betaflight's own (tuned
# for a 5-inch racer: roll 45/80/30 P/I/D + feedforward 120, yaw 45/80/0, angle_p_gain 50,
# angle_feedforward 50). On the default airframe (0.84 kg, Izz 0.011 kg m², rotor torque
# 0.016 m per N), measured here (``loadcam sim --attitude-response --fc betaflight-sitl``,
# stick steps of 10° in ANGLE mode, the vehicle on a stand, medians of 8 steps):
# * yaw is I-dominated with Betaflight's yaw PID (authority ~20x below a racer's): a ~1 Hz
#   limit cycle of ±5° with ±0.15 motor swings. Yaw P 135 tracks a 36 deg/s step and
#   settles without oscillation;
# * angle_p_gain 50 (5 deg/s per degree of angle error) is 3x slower than the attitude
#   response loadcam's position and swing-free loops are tuned on: the 1 m step grew a
#   0.6 s pitch oscillation and diverged;
# * angle_p_gain 150 (the first quad450): 46 % overshoot, fitted zeta 0.33 (omega 18.8 rad/s,
#   delay 12 ms); the stick step's angle feedforward kicks the rate loop. With
#   angle_feedforward 0: 19 % (zeta 0.48); also d 45 on roll/pitch: 19 %;
# * angle_p_gain 100 with angle_feedforward 0: 2 % overshoot, rise 10-90 % 102 ms, 5 %
#   settling 165 ms, fitted omega 23.4 rad/s, zeta 0.78, delay 30 ms (from the SET_RAW_RC
#   write): well damped and faster than the simulator's angle-mode model (15 rad/s, 0.9).
# ``quad450`` = yaw P 135, angle_p_gain 100, angle_feedforward 0; everything else
# Betaflight's.
PID_PROFILES: dict[str, dict[str, int]] = {
    "default": {},
    "quad450": {"p_yaw": 135, "angle_p_gain": 100, "angle_feedforward": 0},
}


def pid_profile_lines(name: str) -> list[str]:
    if name not in PID_PROFILES:
        raise SitlError(f"unknown PID profile {name!r} (one of {', '.join(PID_PROFILES)})")
    return [f"set {k} = {v}" for k, v in PID_PROFILES[name].items()]


def quad_params(cfg: Any) -> QuadParams:
    """The rigid body of ``sim.airframe`` (mass = control.mass_kg - load.mass_kg)."""
    air, s = cfg.sim.airframe, cfg.sim
    mass = cfg.control.mass_kg - cfg.load.mass_kg
    weight = cfg.control.mass_kg * 9.80665  # thrust-to-weight counts the load, as in physics
    return QuadParams(
        mass_kg=mass,
        inertia_kg_m2=tuple(air.inertia_kg_m2),  # type: ignore[arg-type]
        arm_length_m=air.arm_length_m,
        max_thrust_n=s.max_thrust_to_weight * weight / 4.0,
        thrust_curve_expo=air.thrust_curve_expo,
        motor_time_constant_s=s.motor_time_constant_s,
        yaw_torque_per_thrust_m=air.yaw_torque_per_thrust_m,
        rate_damping_n_m_s=air.rate_damping_n_m_s,
    )


def hover_throttle_us(cfg: Any, idle: float = 0.055, min_check_us: float = 1050.0) -> float:
    """The throttle that holds vehicle and load in this airframe: Betaflight maps throttle
    ``(rc - min_check) / (2000 - min_check)`` onto motor outputs ``idle .. 1`` (measured:
    1300 µs -> 0.303 with idle 0.055, min_check 1050)."""
    q = quad_params(cfg)
    u = q.command_for(cfg.control.mass_kg * 9.80665 / 4.0)
    frac = max(0.0, (u - idle) / (1.0 - idle))
    return min_check_us + frac * (2000.0 - min_check_us)


@dataclass
class LinkCounters:
    """The FDM/motor link as the bridge saw it (``loadcam.sim.bridge``)."""

    fdm_sent: int = 0
    motor_packets: int = 0
    bad_motor_packets: int = 0
    max_fdm_gap_s: float = 0.0
    max_fdm_gap_at_s: float = 0.0  # when it ended, seconds after the first FDM packet
    fdm_gaps_over_10ms: int = 0
    fdm_gaps_over_100ms: int = 0


def bind_udp_port(port: int, what: str) -> socket.socket:
    """A UDP socket bound to loopback ``port`` without SO_REUSEADDR, so it has one owner on
    the host; SitlError naming the port when another process holds it (the SITL's ports are
    fixed, so that is usually another SITL run)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", port))
    except OSError as exc:
        sock.close()
        raise SitlError(
            f"cannot bind UDP {port} for {what} ({exc.strerror}): another SITL run on this "
            "host? (its ports are fixed; one at a time)"
        ) from None
    return sock


class FdmLink:
    """The firmware's UDP links: motor outputs in on 9002 (this side binds it; one owner per
    host), FDM packets out to 9003. Counts packets, bad packets and gaps between FDM sends."""

    def __init__(self, motor_port: int = MOTOR_PORT, fdm_port: int = FDM_PORT) -> None:
        """The firmware's fixed ports by default; tests that play the firmware give
        others (so they never meet a real SITL on the same host)."""
        self.fdm_addr = ("127.0.0.1", fdm_port)
        self.counters = LinkCounters()
        self.motors = (0.0, 0.0, 0.0, 0.0)
        self._last_fdm: float | None = None
        self._first_fdm = 0.0
        self._rx = bind_udp_port(motor_port, "the firmware's motor outputs")
        self._rx.setblocking(False)
        self._tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    @property
    def armed(self) -> bool:
        """Disarmed outputs are 0.0; armed idle is above ARMED_MOTOR_MIN."""
        return max(self.motors) > ARMED_MOTOR_MIN

    def read_motors(self) -> tuple[float, float, float, float]:
        """Drain the motor packets that arrived; the newest valid one wins."""
        while True:
            try:
                data = self._rx.recv(64)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if len(data) != MOTORS.size:
                self.counters.bad_motor_packets += 1
                continue
            vals = MOTORS.unpack(data)
            if not all(math.isfinite(v) for v in vals):
                self.counters.bad_motor_packets += 1
                continue
            self.motors = (vals[0], vals[1], vals[2], vals[3])
            self.counters.motor_packets += 1
        return self.motors

    def send_fdm(self, quad: QuadX, state: ph.SimState) -> None:
        now = time.monotonic()
        k = self.counters
        if self._last_fdm is not None:
            gap = now - self._last_fdm
            if gap > k.max_fdm_gap_s:
                k.max_fdm_gap_s, k.max_fdm_gap_at_s = gap, now - self._first_fdm
            k.fdm_gaps_over_10ms += gap > 0.010
            k.fdm_gaps_over_100ms += gap > 0.100
        else:
            self._first_fdm = now
        self._last_fdm = now
        with contextlib.suppress(OSError):
            # Constant timestamp: the firmware clock stays at 1x (module docstring).
            self._tx.sendto(fdm_packet(quad, state, FDM_TIMESTAMP_S), self.fdm_addr)
            k.fdm_sent += 1

    def resume(self) -> None:
        """FDM goes out again after a hold (a firmware restart): the hold is no gap."""
        self._last_fdm = None if self._last_fdm is None else time.monotonic()

    def close(self) -> None:
        self._rx.close()
        self._tx.close()


def fdm_packet(quad: QuadX, state: ph.SimState, t_s: float) -> bytes:
    """The 144-byte FDM packet of the rigid body ``quad`` (rotation) and ``state``
    (translation): module docstring for the fields and signs."""
    p, qr, r = (float(v) for v in quad.w)
    f = quad.specific_force_body  # FRD
    acc = (-float(f[0]), float(f[1]), float(f[2]))  # -(FLU) = (-fx, fy, fz)
    w, x, y, z = _quaternion(quad.r)
    n, e, d = (float(v) for v in state.vehicle_pos)
    vn, ve, vd = (float(v) for v in state.vehicle_vel)
    lat = HOME_LAT_DEG + math.degrees(n / EARTH_RADIUS_M)
    lon = HOME_LON_DEG + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
    return FDM.pack(t_s, p, qr, -r, *acc, w, x, y, z, ve, vn, -vd, lon, lat, -d, 101325.0)


@dataclass
class _PortState:
    """What the world reads from its flight controller (see world.FlightControllerPort)."""

    armed: bool
    failsafe: bool = False
    rc_us: tuple[int, ...] = (1500, 1500, 1500, 1000, 1000)
    arming_disable_names: list[str] = field(default_factory=list)


CONFIG_ATTEMPTS = 2  # a --config run killed by a signal is run once more


class _FdmGuard:
    """Holds UDP ``port`` (without SO_REUSEADDR, so the firmware's own bind of it fails and
    its FDM socket stays unbound) and counts the packets that arrive meanwhile."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.packets = 0
        self.senders: set[str] = set()
        self._sock = bind_udp_port(port, "holding the firmware's FDM port while it is configured")
        self._sock.settimeout(0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, name="sitl-fdm-guard", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                _data, addr = self._sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            self.packets += 1
            self.senders.add(f"{addr[0]}:{addr[1]}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._sock.close()

    def __enter__(self) -> _FdmGuard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _exit_text(returncode: int) -> str:
    if returncode < 0:
        with contextlib.suppress(ValueError):
            return f"was killed by {signal.Signals(-returncode).name}"
        return f"was killed by signal {-returncode}"
    return f"exited {returncode}"


def configure_firmware(
    binary: Path,
    workdir: Path,
    lines: list[str],
    *,
    fdm_port: int = FDM_PORT,
    timeout_s: float = 60.0,
) -> list[str]:
    """The firmware's configuration step: ``binary --config FILE`` runs the CLI ``lines``,
    saves ``eeprom.bin`` in ``workdir`` and exits. Returns one note per event worth a line
    in the report (a crashed run that was run again, FDM packets kept away).

    No FDM packet may reach the firmware while it configures. Its UDP thread starts in
    ``systemInit()``, before the virtual IMU exists, and hands each packet to
    ``virtualAccSet(virtualAccDev, …)`` (``src/platform/SIMULATOR/sitl.c`` ``updateState``);
    with the device pointer still NULL, ``accDevLock`` locks a NULL mutex: SIGSEGV. Measured
    on 2026.12.0-alpha with FDM at 500 Hz to UDP 9003 during ``--config``: 5 of 10 runs
    killed (gdb: ``udpThread`` -> ``pthread_mutex_lock(NULL)``), 0 of 10 without FDM. So
    this step holds that UDP port itself for the run (see :class:`_FdmGuard`; the
    configuration needs no FDM), and a run killed by a signal anyway is reported in one
    line and run once more."""
    cli = workdir / "loadcam-sitl.cli"
    cli.write_text("\n".join(lines) + "\n", encoding="utf-8")
    eeprom = workdir / "eeprom.bin"
    log_path = workdir / "betaflight-config.log"
    notes: list[str] = []
    for attempt in range(1, CONFIG_ATTEMPTS + 1):
        eeprom.unlink(missing_ok=True)  # a killed run may leave a half-written one
        with _FdmGuard(fdm_port) as guard, log_path.open("wb") as log:
            try:
                done = subprocess.run(
                    [str(binary), "--config", cli.name],
                    cwd=workdir,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    timeout=timeout_s,
                )
            except (OSError, subprocess.TimeoutExpired) as exc:
                raise SitlError(f"{binary} --config failed: {exc}") from None
        if guard.packets:
            notes.append(
                f"config {attempt}: {guard.packets} FDM packets to UDP {fdm_port} from "
                f"{', '.join(sorted(guard.senders))} kept from the firmware (another bridge running?)"
            )
        if done.returncode == 0 and eeprom.exists():
            return notes
        why = _exit_text(done.returncode)
        if done.returncode == 0:
            why += " without saving eeprom.bin"
        if done.returncode >= 0 or attempt == CONFIG_ATTEMPTS:
            raise SitlError(
                f"{binary} --config {why} (run {attempt} of {CONFIG_ATTEMPTS}; see {log_path})"
            )
        notes.append(f"config {attempt}: {binary.name} --config {why}; ran it again")
    raise SitlError(f"{binary} --config: no run left")  # not reached: the last run raises


class BetaflightSitl:
    """The firmware process; with :func:`loadcam.sim.bridge.start_bridge` also the bridge
    process that flies its rigid body. ``start()`` before the world, ``close()``
    after; the world's flight-controller port (``state()``, ``set_vehicle_state()``)."""

    def __init__(self, binary: Path, cfg: Any, workdir: Path) -> None:
        self.binary = binary
        self.cfg = cfg
        self.workdir = workdir
        self.proc: subprocess.Popen[bytes] | None = None
        self.bridge: Any = None  # loadcam.sim.bridge.Bridge, set by bridge.start_bridge
        self.log_path = workdir / "betaflight.log"
        self.started_s = 0.0
        self.boot_s = 0.0
        self.scheduling = "normal"
        self.restarts: list[str] = []  # why the firmware was started again (boot, BOOTGRACE)

    # ---- process

    def start(self) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.log_path.unlink(missing_ok=True)
        for stale in ("eeprom.bin",):
            with contextlib.suppress(FileNotFoundError):
                (self.workdir / stale).unlink()
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.settimeout(0.2)
            if probe.connect_ex(("127.0.0.1", MSP_PORT)) == 0:
                raise SitlError(
                    f"TCP {MSP_PORT} is already taken: another SITL runs on this host "
                    "(its ports are fixed; one at a time)"
                )
        # Its notes (a crashed run that was run again, FDM kept away) go in the report.
        self.restarts.extend(configure_firmware(self.binary, self.workdir, generated_cli(self.cfg)))
        for attempt in range(BOOT_ATTEMPTS):
            try:
                self._boot()
                return
            except _BootFailed as exc:
                self._stop_process()
                self.restarts.append(f"boot {attempt + 1}: {exc}")
        raise SitlError(
            f"the SITL did not answer MSP on TCP {MSP_PORT} in {BOOT_ATTEMPTS} starts of "
            f"{BOOT_TIMEOUT_S:.0f} s each (see {self.log_path})"
        )

    def _boot(self) -> None:
        """Start the firmware process (its saved configuration) and wait until MSP answers."""
        seen_from = self.log_path.stat().st_size if self.log_path.exists() else 0
        with self.log_path.open("ab") as log:
            t0 = time.monotonic()
            self.proc = subprocess.Popen(
                [str(self.binary)],
                cwd=self.workdir,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        prio = self.cfg.sim.sitl_rt_priority
        self.scheduling = set_realtime(self.proc.pid, prio)  # its threads inherit it
        self.started_s = t0
        deadline = t0 + BOOT_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SitlError(f"the SITL exited {self.proc.returncode} (see {self.log_path})")
            with self.log_path.open("rb") as f:
                f.seek(seen_from)
                if b"bind port 5761" in f.read():
                    break
            time.sleep(0.05)
        # Threads started before the call above did not inherit it.
        self.scheduling = set_realtime_threads(self.proc.pid, prio)
        # The port listens before the firmware's TCP thread accepts (seconds on a loaded
        # host): wait until MSP answers, then hand the one client slot back.
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SitlError(f"the SITL exited {self.proc.returncode} (see {self.log_path})")
            with (
                contextlib.suppress(MspError),
                MspClient(
                    f"tcp://127.0.0.1:{MSP_PORT}", timeout_s=0.25, retries=1, down_after=0
                ) as c,
            ):
                c.api_version()
                self.boot_s = time.monotonic() - t0
                if self.bridge is not None:
                    self.bridge.set_firmware_pid(self.proc.pid)
                    self.bridge.hold_fdm(False)
                return
            time.sleep(0.2)
        raise _BootFailed(f"no MSP answer in {BOOT_TIMEOUT_S:.0f} s")

    def restart(self, why: str) -> None:
        """Stop the firmware process and start it again (same saved configuration)."""
        self.restarts.append(why)
        if self.bridge is not None:
            # No FDM into a booting firmware: before its IMU driver is up, a packet makes
            # the SITL dereference a null device (SIGSEGV); resumed once MSP answers.
            self.bridge.hold_fdm(True)
        self._stop_process()
        self._boot()

    def _stop_process(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=3)

    def close(self) -> None:
        if self.bridge is not None:
            self.bridge.close()
        self._stop_process()

    def __enter__(self) -> BetaflightSitl:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def preflight(
        self,
        cfg: Any,
        *,
        should_stop: Any = None,
        tick: Any = None,
        timeout_s: float = 30.0,
    ) -> dict[str, Any]:
        """Before ``loadcam control`` takes the one MSP port: who the firmware is, and wait
        until nothing but RXLOSS (no RC yet) blocks arming: the FDM stream has cleared
        ANGLE and the boot grace time (``pwr_on_arm_grace``, 5 s) is over."""
        t0 = time.monotonic()
        seen: list[str] = []
        for attempt in range(GRACE_RESTARTS + 1):
            try:
                api, variant, version, stuck = self._wait_ready(
                    cfg, seen, t0, timeout_s, should_stop, tick, attempt < GRACE_RESTARTS
                )
            except MspError as exc:
                raise SitlError(f"the firmware's MSP port: {exc}") from None
            if not stuck:
                break
            # docs/fc-setup.md §8: a start whose scheduler fell a gyro period behind right
            # after its init never runs the gyro/PID/RX loop again; BOOTGRACE, cleared only
            # by that loop's RX task, stays set although RC and FDM flow. Start it again.
            self.restart(f"BOOTGRACE still set {GRACE_STUCK_S:.0f} s after the start")
        return {
            "variant": variant.identifier,
            "fc_version": str(version),
            "api_version": str(api),
            "flags_while_booting": seen,
            "ready_after_boot_s": round(time.monotonic() - self.started_s, 2),
            "restarts": list(self.restarts),
        }

    def _wait_ready(
        self,
        cfg: Any,
        seen: list[str],
        t0: float,
        timeout_s: float,
        should_stop: Any,
        tick: Any,
        may_restart: bool,
    ) -> tuple[Any, Any, Any, bool]:
        """One firmware start's wait (see :meth:`preflight`); the last item says the boot
        grace flag stuck and a restart is wanted."""
        with MspClient(f"tcp://127.0.0.1:{MSP_PORT}", timeout_s=0.3, retries=3) as c:
            # Right after boot (and on a loaded host for seconds) the firmware's TCP
            # thread may not accept yet although the port listens: retry until it talks.
            while True:
                try:
                    api = c.api_version()
                    break
                except MspError:
                    if time.monotonic() - t0 > timeout_s:
                        raise
                    if tick is not None:
                        tick("preflight")
                    time.sleep(0.2)
            variant, version = c.fc_variant(), c.fc_version()
            disarmed = RcCommand(throttle=1000, aux=(round(cfg.control.disarm_us),))
            while True:
                c.set_raw_rc(disarmed)  # a receiver that talks, switch low, as a radio would
                names = c.status().arming_disable_names or []
                seen[:] = sorted(set(seen) | set(names))
                if set(names) <= {"RXLOSS"}:
                    return api, variant, version, False  # RXLOSS returns once RC stops
                since_boot = time.monotonic() - self.started_s
                if may_restart and "BOOTGRACE" in names and since_boot > GRACE_STUCK_S:
                    return api, variant, version, True
                if time.monotonic() - t0 > timeout_s:
                    raise SitlError(
                        f"the firmware still refuses to arm {timeout_s:.0f} s after boot: "
                        f"{', '.join(names)} (see {self.log_path})"
                    )
                if should_stop is not None and should_stop():
                    raise KeyboardInterrupt
                if tick is not None:
                    tick("preflight")
                time.sleep(0.1)

    # ---- world's flight-controller port

    def state(self) -> _PortState:
        return _PortState(armed=self.bridge is not None and self.bridge.armed)

    def set_vehicle_state(self, *args: Any, **kwargs: Any) -> None:
        """The firmware measures its attitude from the FDM packets: nothing to hand over."""


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """w, x, y, z of a rotation matrix (only the SITL's synthetic magnetometer uses it)."""
    tr = float(r[0, 0] + r[1, 1] + r[2, 2])
    w = math.sqrt(max(0.0, 1.0 + tr)) / 2.0
    if w < 1e-6:
        return 0.0, 1.0, 0.0, 0.0
    return (
        w,
        float(r[2, 1] - r[1, 2]) / (4 * w),
        float(r[0, 2] - r[2, 0]) / (4 * w),
        float(r[1, 0] - r[0, 1]) / (4 * w),
    )


def which(spec: str) -> str:
    """``betaflight-sitl`` for the report (with the binary's name)."""
    try:
        return f"betaflight-sitl ({find_binary(spec).name})"
    except SitlError:
        return "betaflight-sitl"


def flight_summary(run_dir: Path) -> dict[str, Any] | None:
    """The firmware-in-the-loop figures of one run (None when the SITL did not fly it):
    arming delay (the script's arm put to the firmware's motors at idle), the controller's
    loop rate while armed (one SET_RAW_RC out and one fresh MSP_ATTITUDE in per loop), its
    RC gaps, and the FDM stream."""
    import csv
    import json

    try:
        meta = json.loads((run_dir / "scenario.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    fc = meta.get("fc")
    if not isinstance(fc, dict) or fc.get("kind") != "betaflight-sitl":
        return None
    t_arm_put = meta.get("t_arm_put_s")
    t_armed = None
    with contextlib.suppress(OSError), (run_dir / "truth.csv").open(encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if t_arm_put is not None and row.get("armed") in ("1", "True"):
                t_armed = float(row["t_s"])
                break
    status = meta.get("control_status") or {}
    counters = status.get("counters") or {}
    link = meta.get("sitl") or {}  # the bridge's stats (loadcam.sim.bridge.BridgeStats)
    world = meta.get("counters") or {}

    def r(v: Any, nd: int = 1) -> Any:
        return None if v is None else round(float(v), nd)

    return {
        "firmware": f"{fc.get('variant')} {fc.get('fc_version')} (MSP API {fc.get('api_version')})",
        "arming_delay_s": None
        if t_armed is None or t_arm_put is None
        else round(t_armed - t_arm_put, 3),
        "flags_while_booting": fc.get("flags_while_booting"),
        "restarts": fc.get("restarts") or [],
        "loop_hz_armed": meta.get("control_loop_hz_armed"),
        "max_rc_gap_ms": counters.get("max_rc_gap_ms"),
        "rc_gaps_over_100ms": counters.get("rc_gaps_over_100ms", 0),
        "scheduling": {
            "bridge": fc.get("bridge_scheduling"),
            "firmware": fc.get("firmware_scheduling"),
            "control": fc.get("control_scheduling"),
        },
        "fdm_packets": link.get("fdm_sent"),
        "fdm_hz": r(link.get("fdm_hz")),
        "fdm_hz_min_1s": r(link.get("fdm_hz_min_1s"), 0),
        "max_fdm_gap_ms": r(1000 * link["max_fdm_gap_s"]) if "max_fdm_gap_s" in link else None,
        "max_fdm_gap_at_s": r(link.get("max_fdm_gap_at_s"), 2),
        "fdm_gaps_over_10ms": link.get("fdm_gaps_over_10ms"),
        "fdm_gaps_over_100ms": link.get("fdm_gaps_over_100ms"),
        "motor_packets": link.get("motor_packets"),
        "max_step_ms": r(link.get("max_step_ms"), 2),
        "bridge_pauses": link.get("pauses"),
        "bridge_paused_s": r(link.get("paused_s"), 2),
        "max_state_delay_ms": r(world.get("max_source_delay_ms")),
        "states_skipped": link.get("ring_skipped"),
        # Why the long gaps happened (loadcam.timing.StallMeter) and what the host took.
        "rc_gap_causes": _causes(counters, "rc_gaps_over_100ms_"),
        "fdm_gap_causes": _causes(link, "fdm_gaps_over_100ms_"),
        "host_steal_s": link.get("host_steal_s"),
        "steal_events": link.get("steal_events"),
        "longest_steal_ms": r(link.get("longest_steal_ms"), 0),
        "pose_from": fc.get("pose_from"),
        "max_pose_gap_ms": r(link.get("max_pose_gap_ms"))
        if link.get("poses")
        else r(1000 * world["max_pose_gap_s"])
        if "max_pose_gap_s" in world
        else None,
        "rt_share": link.get("rt_share"),
        "gc_max_pause_ms": {
            "control": counters.get("gc_max_pause_ms"),
            "bridge": link.get("gc_max_pause_ms"),
        },
    }


def _causes(counts: dict[str, Any], prefix: str) -> dict[str, int]:
    return {c: int(counts.get(prefix + c) or 0) for c in ("steal", "runnable", "other")}
