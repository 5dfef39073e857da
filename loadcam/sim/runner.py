"""One scenario end to end: the simulated world in this process, ``loadcam track`` and
``loadcam control`` as two separate OS processes, all on their own loopback ports.

Per run (``run_scenario``):

* free loopback ports for this run's Zenoh listener and its simulated flight controller's
  MSP TCP server, so several simulators on one host never meet; multicast scouting off;
* ``OUT/config.yaml``: the configuration the children run with (bus endpoints, the FC
  URL, ``blackbox.dir = OUT/blackbox``, ``control.manual_source = bus``: the simulated
  FC's only receiver is MSP, so there is no pilot radio to read back;
  ``control.pose_timeout_s`` at least 0.5 s: the pose comes from a process on the same,
  possibly loaded, host); their stdout/stderr go to ``OUT/track.log`` and
  ``OUT/control.log``;
* the scenario script (:mod:`loadcam.sim.scenarios`) driven on the simulated clock through
  the controller's public inputs only (``control/mode``, ``control/setpoint``,
  ``control/trajectory``, ``control/arm`` puts, docs/design.md §3);
* the logs ``truth.csv``, ``track.csv``, ``scenario.json`` and the figures recomputed from
  them (:func:`loadcam.sim.report.scenario_figures`);
* the children are always torn down (disarm put, SIGINT, then SIGKILL after a grace
  period), also on Ctrl-C or an error.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import yaml

from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig, Config, to_dict
from loadcam.output import command_prefix
from loadcam.sim import logs, report, scenarios
from loadcam.sim import sitl as bf
from loadcam.sim.bridge import start_bridge
from loadcam.sim.camera import RenderProcess
from loadcam.sim.fc import SimFlightController
from loadcam.sim.physics import swing_magnitude
from loadcam.sim.scenarios import Scenario
from loadcam.sim.world import World
from loadcam.timing import StallMeter, now_ns

READY_TIMEOUT_S = 40.0
GRACE_S = 5.0


class SimError(RuntimeError):
    """The run cannot go on; the message is one line saying why (and where to look)."""


def port_free(port: int, host: str = "127.0.0.1") -> bool:
    """Whether a TCP listener could bind ``host:port`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
        return True


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class StatusLine:
    """A live one-line status on stderr: redrawn in place on a terminal, else one line
    every ``period_s``."""

    def __init__(self, stream: IO[str] | None = None, period_s: float = 1.0) -> None:
        self._stream = stream if stream is not None else sys.stderr
        self._tty = self._stream.isatty()
        self._period = 0.25 if self._tty else period_s
        self._last = 0.0
        self._shown = False

    def show(self, text: str, *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self._period:
            return
        self._last = now
        if self._tty:
            self._stream.write("\r\x1b[2K" + text)
            self._shown = True
        else:
            self._stream.write(text + "\n")
        self._stream.flush()

    def done(self) -> None:
        if self._tty and self._shown:
            self._stream.write("\n")
            self._stream.flush()
            self._shown = False

    def print(self, text: str) -> None:
        self.done()
        self._stream.write(text + "\n")
        self._stream.flush()


@dataclasses.dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path

    def last_lines(self, n: int = 3) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])


def child_config(cfg: Config, zenoh_port: int, fc_port: int, out_dir: Path) -> Config:
    """The children's configuration: this run's endpoints, FC URL and black-box folder."""
    ep = f"tcp/127.0.0.1:{zenoh_port}"
    bus = dataclasses.replace(
        cfg.bus, mode="peer", listen=[ep], connect=[ep], ground_listen=[], multicast_scouting=False
    )
    control = cfg.control
    if hasattr(control, "manual_source"):
        # The simulated FC's only receiver is MSP (as in the thesis): reading its RC back
        # gives the controller's own output, not a pilot's radio, so the pilot (if any) is
        # a ground joystick on control/manual.
        control = dataclasses.replace(control, manual_source="bus")
    if hasattr(control, "pose_timeout_s"):
        # The pose source shares this (possibly loaded) host with everything else; a pose
        # late by a scheduling hiccup is not the mocap loss this timeout is for.
        control = dataclasses.replace(control, pose_timeout_s=max(control.pose_timeout_s, 0.5))
    return dataclasses.replace(
        cfg,
        control=control,
        bus=BusConfig(**to_dict(bus)),
        fc=dataclasses.replace(cfg.fc, url=f"tcp://127.0.0.1:{fc_port}"),
        blackbox=dataclasses.replace(cfg.blackbox, dir=str(out_dir / "blackbox")),
    )


STEAL_WARN = 0.02  # of all CPUs' time, during the firmware's start: warn above it


def host_steal_share(t0: float, steal0: float | None) -> float | None:
    """The share of all CPUs' time the hypervisor took since ``t0`` (``time.monotonic``),
    when the steal counter then read ``steal0`` s; None where the host does not say."""
    steal1, seconds = StallMeter().steal_s(), time.monotonic() - t0
    if steal0 is None or steal1 is None or seconds <= 0:
        return None
    return round((steal1 - steal0) / (seconds * (os.cpu_count() or 1)), 4)


def _spawn(name: str, argv: list[str], out_dir: Path) -> Child:
    log_path = out_dir / f"{name}.log"
    log = log_path.open("wb")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", *argv],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
        start_new_session=True,  # our Ctrl-C does not hit them first: we disarm, then stop them
    )
    log.close()
    return Child(name, proc, log_path)


def _stop_children(children: list[Child]) -> dict[str, int | None]:
    for c in children:
        if c.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                c.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + GRACE_S
    codes: dict[str, int | None] = {}
    for c in children:
        try:
            codes[c.name] = c.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.proc.kill()
            codes[c.name] = c.proc.wait(timeout=5.0)
    return codes


def _check_children(children: list[Child]) -> None:
    for c in children:
        code = c.proc.poll()
        if code is not None:
            raise SimError(
                f"loadcam {c.name} exited with code {code}: {c.last_lines()} (log: {c.log_path})"
            )


def run_meta(scenario: Scenario, cfg: Config, world: World, **extra: Any) -> dict[str, Any]:
    """What a run's ``scenario.json`` says about it, for both drivers (processes, ``--fast``)."""
    return {
        "scenario": scenario.name,
        "kind": scenario.kind,
        "swing_free": scenario.swing_free,
        "description": scenario.description,
        "cable_length_m": cfg.load.cable_length_m,
        "true_cable_length_m": world.params.cable_length_m,
        "load_mass_kg": world.params.load_mass_kg,
        "vehicle_mass_kg": world.params.vehicle_mass_kg,
        "period_s": world.params.pendulum_period_s,
        "camera_fps": cfg.camera.fps,
        "camera_latency_ms": cfg.camera.latency_ms,
        "start_ned_m": list(world.start_ned_m),
        **extra,
    }


def run_scenario(
    cfg: Config,
    scenario: Scenario,
    out_dir: Path,
    *,
    status: StatusLine | None = None,
    should_stop: Callable[[], bool] | None = None,
    announce: Callable[[str], None] | None = None,
    fc_spec: str = "sim",
    bus_port: int | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` end to end (module docstring); returns its figures. ``fc_spec``
    ``sim`` flies loadcam's simulated FC (angle-mode model); ``betaflight-sitl[:PATH]``
    the real firmware (:mod:`loadcam.sim.sitl`). ``bus_port``: the simulator's Zenoh
    listener (default: a free port), so one monitor follows runs."""

    out_dir.mkdir(parents=True, exist_ok=True)
    status = status or StatusLine()
    zenoh_port = bus_port or free_port()
    vid = cfg.vehicle.id
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    opened = contextlib.ExitStack()  # closed in reverse order, whatever happens
    fc_meta: dict[str, Any] = {"kind": "sim", "what": "loadcam's simulated FC (angle-mode model)"}
    sitl_fc: Any = None
    try:
        fc_clock: list[Callable[[], float]] = [lambda: 0.0]
        fc: Any
        if fc_spec.startswith("betaflight-sitl"):
            try:
                binary = bf.find_binary(fc_spec)
            except bf.SitlError as exc:
                raise SimError(str(exc)) from None
            # The controller's hover feedforward for this airframe (it learns the rest).
            hover = round(bf.hover_throttle_us(cfg))
            cfg = dataclasses.replace(
                cfg, control=dataclasses.replace(cfg.control, hover_throttle_us=hover)
            )
            sitl_fc = bf.BetaflightSitl(binary, cfg, out_dir / "sitl")
            opened.callback(sitl_fc.close)
            host_before = (time.monotonic(), StallMeter().steal_s())
            try:
                sitl_fc.start()
            except bf.SitlError as exc:
                raise SimError(str(exc)) from None
            try:
                bridge = start_bridge(sitl_fc, warn=announce)
            except bf.SitlError as exc:
                raise SimError(str(exc)) from None
            fc, fc_port = sitl_fc, bf.MSP_PORT
            fc_meta = {
                "kind": "betaflight-sitl",
                "binary": str(binary),
                "generated_cli": bf.generated_cli(cfg),
                "hover_throttle_us": hover,
                "boot_s": round(sitl_fc.boot_s, 2),
                "firmware_scheduling": sitl_fc.scheduling,
                "bridge_scheduling": bridge.ready.get("scheduling"),
            }
        else:
            fc = SimFlightController(
                rcmap=cfg.control.rcmap,
                clock=lambda: fc_clock[0](),
                msp_rate_hz=cfg.fc.sim_serial_rate_hz,
            )
            opened.callback(fc.close)
            fc_port = fc.serve_tcp("127.0.0.1", 0)
        ccfg = child_config(cfg, zenoh_port, fc_port, out_dir)
        cfg_path = out_dir / "config.yaml"
        cfg_path.write_text(yaml.safe_dump(to_dict(ccfg), sort_keys=False), encoding="utf-8")
        bus = Bus(open_session(ccfg.bus, listen=[endpoint], connect=[]), vid)
        opened.callback(bus.close)
        # Threads of this process (physics, the FC's MSP server, Zenoh) must answer within
        # milliseconds even on a loaded machine: switch between them often; render elsewhere.
        opened.callback(sys.setswitchinterval, sys.getswitchinterval())
        sys.setswitchinterval(0.001)
        camera = RenderProcess(ccfg)
        opened.callback(camera.close)
        truth_log = logs.CsvLog(out_dir / "truth.csv", logs.TRUTH_COLUMNS)
        opened.callback(truth_log.close)
        track_log = logs.CsvLog(out_dir / "track.csv", logs.TRACK_COLUMNS)
        opened.callback(track_log.close)
        world = World(
            ccfg,
            fc,
            bus,
            truth_log=truth_log,
            camera=camera,
            source=sitl_fc.bridge if sitl_fc is not None else None,
        )
        fc_clock[0] = world.sim_clock_s  # the FC's RX-loss and failsafe timers on sim time
        if sitl_fc is not None and sitl_fc.bridge is not None:
            # The pose the controller flies on comes from the real-time bridge, so a
            # starved simulator process (normal priority, a loaded host) cannot delay it.
            why = sitl_fc.bridge.publish_pose(endpoint, vid)
            if why and announce is not None:
                announce(f"loadcam sim: warning: {why}; the simulator publishes it")
            fc_meta["pose_from"] = (
                f"bridge ({sitl_fc.bridge.pose_scheduling})" if not why else "simulator (normal)"
            )
        loads = bus.queue("load", maxsize=8192)
        control_state = bus.latest("control/state")
        statuses = bus.queue("status", maxsize=1024)
        last_control_status: list[Any] = [None]
        armed_fps: list[float] = []  # the controller's loop rate (= RC and attitude rate)
    except BaseException:
        opened.close()
        raise
    children: list[Child] = []
    meta = run_meta(scenario, cfg, world, zenoh_endpoint=endpoint, fc_url=ccfg.fc.url, fc=fc_meta)
    stopped = should_stop or (lambda: False)
    start = world.start_ned_m

    def put(topic: str, fields: dict[str, Any]) -> None:
        bus.publish(topic, fields)

    def drain_loads() -> None:
        for item in loads.drain():
            m = item.msg
            sw = m.swing_rad or (math.nan, math.nan)
            track_log.write(
                {
                    "t_rx_ns": item.t_rx_ns,
                    "seq": m.seq,
                    "t_capture_ns": m.t_capture_ns,
                    "valid": m.valid,
                    "swing_n_rad": sw[0],
                    "swing_e_rad": sw[1],
                    "latency_ms": m.latency_ms,
                }
            )

    def tick(label: str) -> None:
        """Keep the logs drained, check the children, redraw the status line."""
        drain_loads()
        for item in statuses.drain():
            if getattr(item.msg, "process", None) == "control":
                last_control_status[0] = item.msg
                if item.msg.armed and item.msg.fps:
                    armed_fps.append(float(item.msg.fps))
        _check_children(children)
        if world.counters.fatal:
            raise SimError(world.counters.fatal)
        state, _ = world.snapshot()
        cs = control_state.get()
        q = state.vehicle_pos
        status.show(
            f"[{scenario.name}] t={world.t_s:5.1f}s {label:<9} swing={math.degrees(swing_magnitude(state.load_vector)):5.1f}° "
            f"pos=({q[0]:+.2f},{q[1]:+.2f},{-q[2]:.2f}) mode={cs.mode if cs is not None else '-'} "
            f"fc={'ARMED' if world.armed else 'disarmed'}{' FAILSAFE' if world.failsafe else ''} "
            f"frames={world.counters.frames_sent} loads={track_log.rows} lag={world.counters.lag_s * 1000:.0f}ms"
        )

    def wait(t_s: float, label: str) -> None:
        while world.t_s < t_s:
            if stopped():
                raise KeyboardInterrupt
            tick(label)
            time.sleep(0.02)

    def wait_for(
        cond: Callable[[], bool], timeout_s: float, what: str, label: str, fail: bool = True
    ) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if stopped():
                raise KeyboardInterrupt
            if time.monotonic() > deadline:
                if not fail:
                    return
                st = fc.state()
                hints = "; ".join(f"{c.name}: {c.last_lines(2)}" for c in children)
                hints += (
                    f"; FC: armed={st.armed} arming disabled by "
                    f"{','.join(st.arming_disable_names) or 'nothing'}, rc={list(st.rc_us[:6])}"
                )
                raise SimError(f"{what} within {timeout_s:.0f} s ({hints})")
            tick(label)
            time.sleep(0.02)

    if announce is not None:
        watch = (
            ""
            if bus_port
            else (
                f"; watch from another terminal with: {command_prefix()} monitor --vehicle {vid} "
                f"--connect {endpoint}"
            )
        )
        announce(f"bus {endpoint} (vehicle {vid}), FC {ccfg.fc.url}, logs in {out_dir}{watch}")
    try:
        world.start()
        meta["t_started_ns"] = now_ns()
        if sitl_fc is not None:
            # The firmware's own checks before loadcam control takes its one MSP port.
            try:
                fc_meta.update(sitl_fc.preflight(ccfg, should_stop=stopped, tick=tick))
            except bf.SitlError as exc:
                raise SimError(str(exc)) from None
            fc_meta["preflight_steal"] = steal = host_steal_share(*host_before)
            if steal is not None and steal > STEAL_WARN and announce is not None:
                announce(
                    f"loadcam sim: warning: the hypervisor took {steal:.0%} of this host's CPU "
                    "time during the firmware's start (steal): expect RC and FDM gaps that no "
                    "priority inside this machine prevents (docs/fc-setup.md §8)"
                )
        children.append(
            _spawn(
                "track",
                [
                    "track",
                    "--config",
                    str(cfg_path),
                    "--source",
                    f"zenoh:loadcam/{vid}/camera/frame",
                ],
                out_dir,
            )
        )
        children.append(
            _spawn("control", ["control", "--config", str(cfg_path), "--fc", ccfg.fc.url], out_dir)
        )
        if sitl_fc is not None and sitl_fc.bridge is not None:
            sitl_fc.bridge.stop_with([c.proc.pid for c in children])  # if this process dies
        wait_for(
            lambda: track_log.rows > 0,
            READY_TIMEOUT_S,
            "no load message from loadcam track",
            "starting",
        )
        wait_for(
            lambda: control_state.get() is not None,
            READY_TIMEOUT_S,
            "no control/state from loadcam control",
            "starting",
        )
        if sitl_fc is not None:
            # Its loop is the firmware's receiver: just below the bridge and the firmware,
            # from now on (every thread). Not from its start: its imports, CPU-bound for a
            # second or more, would use up the host's real-time budget
            # (sched_rt_runtime_us) and the kernel would then throttle the bridge too.
            prio = max(0, cfg.sim.sitl_rt_priority - 1) if cfg.sim.sitl_rt_priority else 0
            fc_meta["control_scheduling"] = bf.set_realtime_threads(children[-1].proc.pid, prio)
            # Real firmware: RXLOSS clears ~0.5 s after the controller's RC starts; an arm
            # sent before that is refused and latched until the switch is toggled (1 s).
            wait_for(
                lambda: (
                    (s := last_control_status[0]) is not None
                    and s.fc_arming_disabled is not None
                    and not s.fc_arming_disabled
                ),
                READY_TIMEOUT_S,
                "the firmware still refuses to arm with loadcam control's RC flowing",
                "fc ready",
            )
        lead_in = float(getattr(cfg.control, "traj_lead_in_s", 0.0))
        steps = scenarios.script(scenario, start, lead_in)
        action = next(steps)
        while True:
            if isinstance(action, scenarios.Put):
                put(action.topic, action.fields)
                if action.topic == "control/arm" and action.fields.get("arm"):
                    meta.setdefault("t_arm_put_s", world.t_s)
            elif isinstance(action, scenarios.WaitUntil):
                w = action
                if w.timeout_s > 0:
                    what = "the flight controller did not arm" if w.armed else f"no {w.label}"
                    wait_for(
                        functools.partial(world.reached, w), w.timeout_s, what, w.label, w.fail
                    )
                else:
                    wait(w.t_s, w.label)
            elif isinstance(action, scenarios.Control):
                setattr(world.controls, action.name, action.value)
            elif isinstance(action, scenarios.Mark):
                meta[action.name] = world.t_s
                if action.name == "t_release_s":
                    meta["t_release_ns"] = world.t_start_ns + round(meta[action.name] * 1e9)
            try:
                action = steps.send(world.t_s)
            except StopIteration:
                break
    finally:
        status.done()
        with contextlib.suppress(Exception):  # best effort: the bus may be what failed
            put("control/arm", {"arm": False})  # (on an error or Ctrl-C mid-flight)
            time.sleep(0.2)
        codes = _stop_children(children)
        world.stop()
        drain_loads()
        meta["exit_codes"] = codes
        if sitl_fc is not None and sitl_fc.bridge is not None:
            meta["sitl"] = sitl_fc.bridge.stop()
        for item in statuses.drain():
            if getattr(item.msg, "process", None) == "control":
                last_control_status[0] = item.msg
        if last_control_status[0] is not None:
            import msgspec

            meta["control_status"] = msgspec.to_builtins(last_control_status[0])
        if armed_fps:  # each loop sends one SET_RAW_RC and reads one fresh MSP_ATTITUDE
            fps = sorted(armed_fps)
            meta["control_loop_hz_armed"] = {
                "min": fps[0],
                "median": fps[len(fps) // 2],
                "max": fps[-1],
                "samples": len(fps),
            }
        meta["counters"] = dataclasses.asdict(world.counters)
        meta["slack_steps"] = world.counters.slack_steps
        meta["bus_counters"] = bus.counters.snapshot()
        meta["t_finished_ns"] = now_ns()
        opened.close()
        (out_dir / "scenario.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    figures = report.scenario_figures(out_dir)
    return figures
