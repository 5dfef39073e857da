"""The Betaflight SITL bridge: the rigid body, its load and the firmware's UDP links in a
process of their own, at real-time priority where permitted.

``loadcam sim --fc betaflight-sitl`` starts it (``python -m loadcam.sim.bridge``) next to
the firmware. Inside, one loop steps :class:`loadcam.sim.quadx.QuadX` with the cable and
load (:func:`loadcam.sim.physics.step`) at ``sim.physics_hz`` on the host clock: read the
firmware's newest motor outputs (UDP 9002), step, send the FDM packet (UDP 9003), publish
the state. Nothing else runs in that interpreter, so the simulator's Zenoh traffic, camera
requests and status line (its own process, its own GIL) cannot delay an FDM packet; under
``SCHED_FIFO`` (``sim.sitl_rt_priority``) the host's other work cannot either, short of
real-time tasks of its own.

* **State out**: a ring of fixed-size float64 records in a shared file mapping (``RING``,
  one record per physics step, ``RING_SLOTS`` deep); the simulator's world
  (:class:`loadcam.sim.world.World` with ``source=``) reads every new record a few
  milliseconds after it is written and publishes pose, truth and camera frames from it.
  A reader that falls more than ``RING_SLOTS`` records behind skips the overwritten ones
  (counted). Each slot carries its sequence number, written last-but-checked (a torn read
  is detected and counted, never used).
* **Commands in**: JSON lines on stdin: ``{"go": t_start_ns}`` (simulated time 0 is that
  host instant), ``{"controls": {"held", "push_ned_n", "push_until_ns"}}``,
  ``{"firmware_pid": pid}`` (after a restart), ``{"hold_fdm": bool}`` (no FDM while the
  firmware restarts), ``{"pose_bus": {"endpoint", "vehicle"}}`` (before ``go``: publish
  ``vehicle/pose`` there), ``{"stop_with": [pids]}``, ``{"stop": 1}``.
  End of stdin (the simulator died, even by SIGKILL) stops the bridge, the run's other
  processes (``stop_with``: SIGINT) **and the firmware**: nothing outlives the run.
* **Replies out**: JSON lines on stdout: ``{"ready": {...}}`` once bound and scheduled (or
  ``{"error": "one line"}``), ``{"stats": {...}}`` when it stops: FDM packets and rate (the
  average and the lowest of whole one-second windows), gaps between FDM packets, pauses,
  how it was scheduled, the slowest step.
* **Pauses**: when the loop falls more than ``PAUSE_AFTER_S`` behind the host clock (it was
  not scheduled: a host without real-time priority), simulated time stands still and the
  host-time origin moves on, as the world does for the angle-mode model (counted in the
  stats and in every record). Shorter lags are caught up step by step; the firmware keeps
  its clock at 1x through them (constant FDM timestamp, :mod:`loadcam.sim.sitl`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import mmap
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml
import zenoh

from loadcam.bus import topics
from loadcam.bus.session import Bus, BusError, open_session
from loadcam.config import load_config, to_dict
from loadcam.sim import physics as ph
from loadcam.sim import sitl as bf
from loadcam.sim.quadx import QuadX
from loadcam.sim.world import SourceState, params_from_config, pose_fields, start_position
from loadcam.timing import GcPauses, StallMeter, freeze_heap, now_ns, rt_share

PAUSE_AFTER_S = 0.5  # further behind the host clock than this: pause, not catch up
RING_SLOTS = 4096  # records kept (8 s at 500 Hz)
READY_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 5.0

# One record per physics step, float64 each.
F_SEQ, F_T, F_T0_NS, F_WRITTEN_NS = 0, 1, 2, 3
F_X = 4  # .. F_X + N_STATE - 1
F_TENSION = F_X + ph.N_STATE
F_SLACK, F_JERK, F_GROUND = F_TENSION + 1, F_TENSION + 2, F_TENSION + 3
F_MOTORS = F_GROUND + 1  # 4
F_PAUSES, F_PAUSED_S = F_MOTORS + 4, F_MOTORS + 5
RECORD = F_PAUSED_S + 1
HEADER = 8  # int64: [0] records written, [1] RECORD, [2] RING_SLOTS


class StateRing:
    """Fixed-size records in a shared file mapping: one writer (the bridge), one reader.

    The writer fills a slot with its sequence number set to -1, then the data, then the
    sequence number, then bumps the header's count; the reader copies a slot and keeps it
    only if its sequence number is the one it expects before and after the copy."""

    def __init__(self, path: Path, *, create: bool, slots: int = RING_SLOTS) -> None:
        self.path = path
        size = HEADER * 8 + slots * RECORD * 8
        if create:
            with path.open("wb") as f:
                f.truncate(size)
        self._file = path.open("r+b")
        self._map = mmap.mmap(self._file.fileno(), size)
        self.header = np.frombuffer(self._map, dtype=np.int64, count=HEADER)
        self.slots = np.frombuffer(
            self._map, dtype=np.float64, count=slots * RECORD, offset=HEADER * 8
        ).reshape(slots, RECORD)
        self.n = slots
        if create:
            self.header[:] = 0
            self.header[1], self.header[2] = RECORD, slots
        elif int(self.header[1]) != RECORD or int(self.header[2]) != slots:
            raise ValueError(f"{path}: not a state ring of this layout")
        self.next = 0  # reader: the next sequence number to read
        self.skipped = 0  # reader: records overwritten before they were read
        self.torn = 0  # reader: records changed while being read

    def write(self, record: np.ndarray) -> None:
        seq = int(self.header[0])
        slot = self.slots[seq % self.n]
        slot[F_SEQ] = -1.0
        slot[1:] = record[1:]
        slot[F_SEQ] = float(seq)
        self.header[0] = seq + 1

    def read_new(self) -> list[np.ndarray]:
        head = int(self.header[0])
        if head - self.next > self.n - 16:  # keep clear of the slot being written
            first = head - (self.n - 16)
            self.skipped += first - self.next
            self.next = first
        out = []
        for seq in range(self.next, head):
            slot = self.slots[seq % self.n]
            rec = slot.copy()
            if rec[F_SEQ] != seq or slot[F_SEQ] != seq:
                self.torn += 1
                continue
            out.append(rec)
        self.next = head
        return out

    def newest(self) -> np.ndarray | None:
        """A copy of the newest record (the reader's position does not move)."""
        head = int(self.header[0])
        if head == 0:
            return None
        for _ in range(3):
            rec = self.slots[(head - 1) % self.n].copy()
            if rec[F_SEQ] == head - 1:
                return rec
        return None

    def close(self) -> None:
        # Views into the mapping must go before it can close.
        del self.header, self.slots
        with contextlib.suppress(BufferError):
            self._map.close()
        self._file.close()


def source_state(rec: np.ndarray) -> SourceState:
    motors = rec[F_MOTORS : F_MOTORS + 4]
    return SourceState(
        state=ph.SimState(rec[F_X : F_X + ph.N_STATE].copy(), float(rec[F_T])),
        info=ph.StepInfo(
            float(rec[F_TENSION]), bool(rec[F_SLACK]), bool(rec[F_JERK]), bool(rec[F_GROUND])
        ),
        armed=float(motors.max()) > bf.ARMED_MOTOR_MIN,
        t0_ns=int(rec[F_T0_NS]),
        written_ns=int(rec[F_WRITTEN_NS]),
        pauses=int(rec[F_PAUSES]),
        paused_s=float(rec[F_PAUSED_S]),
        motors=(float(motors[0]), float(motors[1]), float(motors[2]), float(motors[3])),
    )


# ---------------------------------------------------------------- the bridge process


@dataclass
class BridgeStats(bf.LinkCounters):
    """The link's counters and the loop's own figures (the run report's ``sitl``)."""

    scheduling: str = "normal"
    steps: int = 0
    duration_s: float = 0.0
    fdm_hz: float = 0.0  # packets / seconds since the first one
    fdm_hz_min_1s: float = 0.0  # the fewest packets in a whole one-second window
    pauses: int = 0
    paused_s: float = 0.0
    max_lag_s: float = 0.0  # the physics behind the host clock, worst case
    max_step_ms: float = 0.0  # the slowest physics step (compute only)
    mean_step_ms: float = 0.0
    # Why each FDM gap over 100 ms happened (loadcam.timing.StallMeter): the hypervisor
    # took a CPU (steal), the bridge waited runnable (RT throttling, a higher priority), other.
    fdm_gaps_over_100ms_steal: int = 0
    fdm_gaps_over_100ms_runnable: int = 0
    fdm_gaps_over_100ms_other: int = 0
    host_steal_s: float = 0.0  # all CPUs' steal time during the run
    steal_events: int = 0  # a CPU taken by the hypervisor for >= 30 ms (StallMeter)
    longest_steal_ms: float = 0.0
    rt_share: float | None = None  # kernel.sched_rt_runtime_us / _period_us (None: no cap)
    fdm_holds: int = 0  # times FDM was held for a firmware restart
    poses: int = 0  # vehicle/pose messages this process published (0: the world did)
    max_pose_gap_ms: float = 0.0  # the longest host-clock gap between two of them
    pose_errors: int = 0
    gc_collections: int = 0
    gc_max_pause_ms: float = 0.0
    gc_total_ms: float = 0.0
    stopped_by: str = ""


class _Commands:
    """Non-blocking JSON lines from a file descriptor."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buf = b""
        self.eof = False

    def poll(self, timeout_s: float = 0.0) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        ready, _, _ = select.select([self.fd], [], [], timeout_s)
        if not ready:
            return out
        data = os.read(self.fd, 65536)
        if not data:
            self.eof = True
            return out
        self.buf += data
        while b"\n" in self.buf:
            line, self.buf = self.buf.split(b"\n", 1)
            with contextlib.suppress(ValueError):
                msg = json.loads(line)
                if isinstance(msg, dict):
                    out.append(msg)
        return out


def _reply(out: IO[str], **msg: Any) -> None:
    out.write(json.dumps(msg) + "\n")
    out.flush()


def _stop_processes(pids: list[int], first: signal.Signals = signal.SIGTERM) -> None:
    """``first`` to each, then SIGKILL to what is left after 3 s."""
    pids = [p for p in pids if p > 0]
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, first)
    deadline = time.monotonic() + 3.0
    while pids and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = []
        for pid in pids:
            try:
                os.kill(pid, 0)
                alive.append(pid)
            except (ProcessLookupError, PermissionError):
                pass
        pids = alive
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


def _orphaned(fw_pid: int, others: list[int]) -> None:
    """The simulator died: stop the firmware and the run's other processes (its
    ``loadcam track`` / ``loadcam control``: SIGINT, as the simulator would)."""
    _stop_processes(others, signal.SIGINT)
    _stop_processes([fw_pid])


class _PosePublisher:
    """``vehicle/pose`` from the bridge's own states at ``sim.pose_rate_hz`` (the same
    fields and noise as the world's, :func:`loadcam.sim.world.pose_fields`): the pose the
    controller flies on then comes from this real-time process, not the simulator's."""

    def __init__(self, cfg: Any, endpoint: str, vehicle_id: str) -> None:
        bus_cfg = dataclasses.replace(
            cfg.bus, mode="peer", listen=[], connect=[endpoint], ground_listen=[],
            multicast_scouting=False,
        )  # fmt: skip
        self.bus = Bus(open_session(bus_cfg, listen=[], connect=[endpoint]), vehicle_id)
        self.cfg = cfg
        self.rng = np.random.default_rng([cfg.sim.seed, 1])  # not the gusts' stream
        self.period_s = 1.0 / cfg.sim.pose_rate_hz
        self.next_t = 0.0
        self.last_ns = 0
        self.last_error = ""

    def step(self, state: ph.SimState, t0_ns: int, stats: BridgeStats) -> None:
        if state.t_s < self.next_t:
            return
        self.next_t += self.period_s
        try:
            fields_ = pose_fields(state, self.cfg, self.rng)
            self.bus.publish("vehicle/pose", fields_, t_ns=t0_ns + round(state.t_s * 1e9))
        except (topics.MessageError, BusError, zenoh.ZError) as exc:  # counted; FDM goes on
            stats.pose_errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return
        sent = now_ns()
        if self.last_ns:
            stats.max_pose_gap_ms = max(stats.max_pose_gap_ms, (sent - self.last_ns) / 1e6)
        self.last_ns = sent
        stats.poses += 1

    def close(self) -> None:
        with contextlib.suppress(BusError, zenoh.ZError):
            self.bus.close()


def _open_pose_bus(cfg: Any, msg: dict[str, Any], out: IO[str]) -> _PosePublisher | None:
    """The simulator's ``{"pose_bus": {"endpoint", "vehicle"}}``: join its Zenoh bus (before
    ``go``: opening a session takes longer than a physics step), answer how it went, and
    give the session's threads the bridge's real-time priority."""
    spec = msg.get("pose_bus") or {}
    try:
        pub = _PosePublisher(cfg, str(spec["endpoint"]), str(spec["vehicle"]))
    except (BusError, KeyError, TypeError, ValueError) as exc:
        _reply(out, pose_bus={"error": f"{type(exc).__name__}: {exc}"})
        return None
    how = bf.set_realtime_threads(os.getpid(), cfg.sim.sitl_rt_priority)
    _reply(out, pose_bus={"ok": True, "scheduling": how})
    return pub


@dataclass
class _Commanded:
    """What the simulator's commands set, in either phase (before and after ``go``)."""

    fw_pid: int
    held: bool = False
    push: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_until_ns: int = -1
    others: list[int] = field(default_factory=list)  # stopped if the simulator dies
    hold_fdm: bool = False  # no FDM while the firmware restarts (Bridge.hold_fdm)

    def apply(self, msg: dict[str, Any], link: bf.FdmLink, stats: BridgeStats) -> None:
        if "controls" in msg:
            c = msg["controls"]
            self.held = bool(c.get("held", False))
            p = c.get("push_ned_n") or (0.0, 0.0, 0.0)
            self.push = (float(p[0]), float(p[1]), float(p[2]))
            self.push_until_ns = int(c.get("push_until_ns", -1))
        if "firmware_pid" in msg:
            self.fw_pid = int(msg["firmware_pid"])
        if "hold_fdm" in msg:
            self.hold_fdm = bool(msg["hold_fdm"])
            stats.fdm_holds += self.hold_fdm
            if not self.hold_fdm:
                link.resume()
        if "stop_with" in msg:
            self.others = [int(p) for p in msg["stop_with"]]


def run_bridge(
    cfg: Any,
    ring: StateRing,
    commands: _Commands,
    out: IO[str],
    fw_pid: int,
    ports: tuple[int, int] = (bf.MOTOR_PORT, bf.FDM_PORT),
) -> int:
    """The bridge's loop (module docstring); returns the exit code. ``ports``: motor
    outputs in, FDM out (the firmware's fixed ones unless a test plays the firmware)."""
    stats = BridgeStats(scheduling=bf.set_realtime(0, cfg.sim.sitl_rt_priority))
    try:
        link = bf.FdmLink(*ports)
    except bf.SitlError as exc:
        _reply(out, error=str(exc))
        return 2
    params = params_from_config(cfg)
    quad = QuadX(bf.quad_params(cfg))
    state = ph.landed_state(params, start_position(cfg)[:2])
    dt = 1.0 / cfg.sim.physics_hz
    gust_params = ph.GustParams(
        tuple(cfg.sim.wind_ned_m_s),  # type: ignore[arg-type]
        cfg.sim.gust_sigma_m_s,
        cfg.sim.gust_tau_s,
    )
    rng = np.random.default_rng(cfg.sim.seed)
    gust = np.zeros(3)
    cmd = _Commanded(fw_pid=fw_pid)
    pose: _PosePublisher | None = None
    # Start-up is done: no full collection walks the imports mid-flight; count the rest.
    freeze_heap()
    gcp = GcPauses()
    _reply(out, ready={"pid": os.getpid(), "scheduling": stats.scheduling, "dt_s": dt})
    t0_ns = -1
    while t0_ns < 0:  # wait for the world's start
        for msg in commands.poll(0.5):
            cmd.apply(msg, link, stats)
            if "pose_bus" in msg and pose is None:
                pose = _open_pose_bus(cfg, msg, out)
                freeze_heap()  # the session's objects too
            if "go" in msg:
                t0_ns = int(msg["go"])
            if "stop" in msg:
                _reply(out, stats=asdict(stats))
                link.close()
                if pose is not None:
                    pose.close()
                gcp.close()
                return 0
        if commands.eof:
            _orphaned(cmd.fw_pid, cmd.others)
            link.close()
            if pose is not None:
                pose.close()
            gcp.close()
            return 1
    rec = np.zeros(RECORD)
    step_s_total = 0.0
    stalls = StallMeter()
    steal0 = stalls.steal_s()
    stats.rt_share = rt_share()
    first_fdm_ns = last_sent_ns = 0
    windows: dict[int, int] = {}
    stop = ""
    while not stop:
        now = now_ns()
        behind = (now - t0_ns) / 1e9 - state.t_s
        if behind > PAUSE_AFTER_S:
            shift = behind - dt
            t0_ns += round(shift * 1e9)
            stats.pauses += 1
            stats.paused_s += shift
            behind = dt
        stats.max_lag_s = max(stats.max_lag_s, behind)
        stalls.sample()
        while state.t_s + dt <= (now_ns() - t0_ns) / 1e9:
            c0 = time.perf_counter()
            motors = link.read_motors()
            host_t = t0_ns + round(state.t_s * 1e9)
            if gust_params.sigma_m_s > 0:
                gust = ph.gust_step(gust, gust_params, rng, dt)
            wind = np.asarray(gust_params.mean_ned_m_s) + gust
            inputs = ph.Inputs(
                motors_on=link.armed,
                held=cmd.held,
                wind_ned_m_s=(float(wind[0]), float(wind[1]), float(wind[2])),
                load_force_ned_n=cmd.push if host_t < cmd.push_until_ns else (0.0, 0.0, 0.0),
            )
            state, info = quad.step(state, motors, inputs, params, dt)
            long_gaps = link.counters.fdm_gaps_over_100ms
            if not cmd.hold_fdm:
                link.send_fdm(quad, state)
            sent = now_ns()
            if not first_fdm_ns:
                first_fdm_ns = sent
            elif link.counters.fdm_gaps_over_100ms > long_gaps:  # why the link saw one
                name = f"fdm_gaps_over_100ms_{stalls.explain((sent - last_sent_ns) / 1e9)}"
                setattr(stats, name, getattr(stats, name) + 1)
            last_sent_ns = sent
            w = (sent - first_fdm_ns) // 1_000_000_000
            windows[w] = windows.get(w, 0) + 1
            rec[F_T], rec[F_T0_NS], rec[F_WRITTEN_NS] = state.t_s, t0_ns, sent
            rec[F_X : F_X + ph.N_STATE] = state.x
            rec[F_TENSION : F_GROUND + 1] = (
                info.tension_n,
                info.slack,
                info.jerk,
                info.ground_contact,
            )
            rec[F_MOTORS : F_MOTORS + 4] = motors
            rec[F_PAUSES], rec[F_PAUSED_S] = stats.pauses, stats.paused_s
            ring.write(rec)
            if pose is not None:
                pose.step(state, t0_ns, stats)
            stats.steps += 1
            cost = time.perf_counter() - c0
            step_s_total += cost
            stats.max_step_ms = max(stats.max_step_ms, 1000 * cost)
        for msg in commands.poll(0.0):
            cmd.apply(msg, link, stats)
            if "stop" in msg:
                stop = "stop command"
        if commands.eof:
            stop = "the simulator went away (stdin closed)"
            break
        wait = (t0_ns + round((state.t_s + dt) * 1e9) - now_ns()) / 1e9
        if wait > 0:
            time.sleep(wait)
    k = link.counters
    for f in fields(bf.LinkCounters):
        setattr(stats, f.name, getattr(k, f.name))
    stats.duration_s = (now_ns() - first_fdm_ns) / 1e9 if first_fdm_ns else 0.0
    if stats.duration_s > 0:
        stats.fdm_hz = k.fdm_sent / stats.duration_s
    whole = [n for w, n in windows.items() if w < stats.duration_s - 1.0]
    stats.fdm_hz_min_1s = float(min(whole)) if whole else 0.0
    stats.mean_step_ms = 1000 * step_s_total / max(1, stats.steps)
    steal1 = stalls.steal_s()
    if steal0 is not None and steal1 is not None:
        stats.host_steal_s = round(steal1 - steal0, 2)
    stats.steal_events, stats.longest_steal_ms = stalls.steal_events, stalls.longest_steal_s * 1e3
    for k_, v in gcp.as_dict().items():
        setattr(stats, k_, v)
    gcp.close()
    stats.stopped_by = stop
    link.close()
    if pose is not None:
        pose.close()
    if commands.eof:
        _orphaned(cmd.fw_pid, cmd.others)
        return 1
    _reply(out, stats=asdict(stats))
    return 0


def main(argv: list[str]) -> int:
    """``python -m loadcam.sim.bridge CONFIG RING FIRMWARE_PID MOTOR_PORT FDM_PORT``
    (started by :class:`Bridge`)."""
    if len(argv) != 5:
        print(
            "usage: python -m loadcam.sim.bridge CONFIG RING FIRMWARE_PID MOTOR_PORT FDM_PORT",
            file=sys.stderr,
        )
        return 2
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the simulator stops it (stop / stdin EOF)
    cfg = load_config(argv[0])
    ring = StateRing(Path(argv[1]), create=False)
    try:
        ports = (int(argv[3]), int(argv[4]))
        return run_bridge(cfg, ring, _Commands(sys.stdin.fileno()), sys.stdout, int(argv[2]), ports)
    finally:
        ring.close()


# ---------------------------------------------------------------- the simulator's side


class BridgeError(bf.SitlError):
    """The bridge process failed (one line)."""


class Bridge:
    """The simulator's handle on the bridge process: start, ``go``, controls, the states
    it wrote (:meth:`states`, the world's ``source``), stop with its stats."""

    def __init__(
        self,
        cfg: Any,
        workdir: Path,
        firmware_pid: int,
        ports: tuple[int, int] = (bf.MOTOR_PORT, bf.FDM_PORT),
    ) -> None:
        self.cfg, self.workdir, self.firmware_pid = cfg, workdir, firmware_pid
        self.ports = ports  # motor outputs in, FDM out
        self.proc: subprocess.Popen[str] | None = None
        self.ring: StateRing | None = None
        self.ready: dict[str, Any] = {}
        self.stats: dict[str, Any] | None = None
        self.log_path = workdir / "bridge.log"
        self._ring_path = _ring_path(workdir)
        self.publishes_pose = False  # vehicle/pose from the bridge (publish_pose), not the world
        self.pose_scheduling = ""

    @property
    def motors(self) -> tuple[float, float, float, float]:
        """The firmware's newest motor outputs (as the bridge last stepped with them)."""
        rec = self.ring.newest() if self.ring is not None else None
        if rec is None:
            return (0.0, 0.0, 0.0, 0.0)
        m = rec[F_MOTORS : F_MOTORS + 4]
        return (float(m[0]), float(m[1]), float(m[2]), float(m[3]))

    @property
    def armed(self) -> bool:
        return max(self.motors) > bf.ARMED_MOTOR_MIN

    def publish_pose(self, endpoint: str, vehicle_id: str) -> str:
        """Have the bridge publish ``vehicle/pose`` on the bus at ``endpoint`` (before
        :meth:`go`); returns "" or why not (then the world goes on publishing it)."""
        self._send(pose_bus={"endpoint": endpoint, "vehicle": vehicle_id})
        msg = self._reply(READY_TIMEOUT_S).get("pose_bus")
        if not isinstance(msg, dict) or not msg.get("ok"):
            why = msg.get("error") if isinstance(msg, dict) else "no answer"
            return f"the SITL bridge cannot publish the pose ({why})"
        self.publishes_pose = True
        self.pose_scheduling = str(msg.get("scheduling", ""))
        return ""

    @property
    def steps(self) -> int:
        """Physics steps written so far."""
        return int(self.ring.header[0]) if self.ring is not None else 0

    @property
    def failed(self) -> str:
        """Why the bridge process is gone while it should run ('' while it runs)."""
        if self.proc is None or self.stats is not None:
            return ""
        code = self.proc.poll()
        if code is None:
            return ""
        return f"the SITL bridge process exited {code} (see {self.log_path})"

    def start(self, warn: Any = None) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        cfg_path = self.workdir / "bridge-config.yaml"
        cfg_path.write_text(yaml.safe_dump(to_dict(self.cfg), sort_keys=False), encoding="utf-8")
        self.ring = StateRing(self._ring_path, create=True)
        log = self.log_path.open("wb")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "loadcam.sim.bridge",
                str(cfg_path),
                str(self._ring_path),
                str(self.firmware_pid),
                str(self.ports[0]),
                str(self.ports[1]),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
            start_new_session=True,  # a Ctrl-C reaches the simulator, which stops it
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )
        log.close()
        msg = self._reply(READY_TIMEOUT_S)
        # Both sides have it mapped (the bridge opens it before it answers): the name can
        # go now, so not even a killed run leaves the file behind.
        with contextlib.suppress(FileNotFoundError):
            self._ring_path.unlink()
        if "error" in msg:
            raise BridgeError(str(msg["error"]))
        if "ready" not in msg:
            raise BridgeError(f"the SITL bridge did not start (see {self.log_path})")
        self.ready = msg["ready"]
        how = str(self.ready.get("scheduling", ""))
        if self.cfg.sim.sitl_rt_priority > 0 and not how.startswith("SCHED_FIFO"):
            (warn or _warn)(
                f"loadcam sim: warning: the SITL bridge runs at {how}; FDM may stall on a "
                "loaded host (root or CAP_SYS_NICE gives it real-time priority)"
            )

    def _reply(self, timeout_s: float) -> dict[str, Any]:
        assert self.proc is not None and self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                line = self.proc.stdout.readline()
                if not line:
                    return {}
                with contextlib.suppress(ValueError):
                    msg = json.loads(line)
                    if isinstance(msg, dict):
                        return msg
            elif self.proc.poll() is not None:
                return {}
        return {}

    def _send(self, **msg: Any) -> None:
        if self.proc is None or self.proc.stdin is None:
            return
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.write(json.dumps(msg) + "\n")
            self.proc.stdin.flush()

    # ---- the world's source

    def go(self, t_start_ns: int) -> None:
        self._send(go=t_start_ns)

    def hold_fdm(self, hold: bool) -> None:
        """Stop (True) or resume (False) sending FDM packets; the physics runs on. For a
        firmware restart: a booting SITL must not get FDM before its IMU driver is up."""
        self._send(hold_fdm=bool(hold))

    def set_firmware_pid(self, pid: int) -> None:
        """The firmware was started again: the process to stop if the simulator dies."""
        self.firmware_pid = pid
        self._send(firmware_pid=pid)

    def stop_with(self, pids: list[int]) -> None:
        """Processes of the run that the bridge stops (SIGINT, then SIGKILL) if this
        process dies: the bridge is the run's dead-man's switch."""
        self._send(stop_with=list(pids))

    def set_controls(
        self, held: bool, push_ned_n: tuple[float, float, float], push_until_ns: int
    ) -> None:
        self._send(
            controls={
                "held": held,
                "push_ned_n": list(push_ned_n),
                "push_until_ns": push_until_ns,
            }
        )

    def states(self) -> list[SourceState]:
        if self.ring is None:
            return []
        return [source_state(r) for r in self.ring.read_new()]

    @property
    def read_counters(self) -> dict[str, int]:
        r = self.ring
        return {"skipped": r.skipped, "torn": r.torn} if r is not None else {}

    # ---- end

    def stop(self) -> dict[str, Any]:
        """Stop the loop; its stats (also kept in ``self.stats``). Idempotent."""
        if self.stats is not None or self.proc is None:
            return self.stats or {}
        if self.proc.poll() is None:
            self._send(stop=1)
            msg = self._reply(STOP_TIMEOUT_S)
            self.stats = dict(msg.get("stats") or {})
        else:
            self.stats = {}
        self.stats.update({f"ring_{k}": v for k, v in self.read_counters.items()})
        return self.stats

    def close(self) -> None:
        if self.proc is not None:
            if self.stats is None and self.proc.poll() is None:
                self.stop()
            for stream in (self.proc.stdin, self.proc.stdout):
                with contextlib.suppress(OSError):
                    if stream is not None:
                        stream.close()
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=STOP_TIMEOUT_S)
        if self.ring is not None:
            self.ring.close()
            self.ring = None
        with contextlib.suppress(FileNotFoundError):
            self._ring_path.unlink()

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _ring_path(workdir: Path) -> Path:
    """A RAM-backed file where the host has one (/dev/shm), else the run's folder."""
    shm = Path("/dev/shm")
    name = f"loadcam-sitl-bridge-{os.getpid()}-{time.monotonic_ns()}.ring"
    return shm / name if shm.is_dir() and os.access(shm, os.W_OK) else workdir / name


def _warn(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def start_bridge(fc: bf.BetaflightSitl, warn: Any = None) -> Bridge:
    """Start the bridge for the running firmware ``fc`` (``fc.bridge`` is set: the
    world's flight-controller port reads the armed state from it; ``fc.close()`` stops it)."""
    if fc.proc is None:
        raise bf.SitlError("start the firmware before its bridge")
    bridge = Bridge(fc.cfg, fc.workdir, firmware_pid=fc.proc.pid)
    fc.bridge = bridge
    bridge.start(warn=warn)
    return bridge


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
