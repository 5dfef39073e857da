"""``loadcam sim --fast``: the scenarios faster than real time, in one process on a
simulated clock.

The real tracker and controller processes keep time with the host's monotonic clock, so
they cannot follow a simulated clock; ``--fast`` runs the *same code* instead of the same
processes, stepped by the simulated clock:

* the same world (:class:`loadcam.sim.world.World`: physics, noise, pose, truth log) and the
  same scenario script (:func:`loadcam.sim.scenarios.script`);
* the same simulated flight controller (:class:`loadcam.sim.fc.SimFlightController` on
  the simulated clock, its serial task at ``fc.sim_serial_rate_hz``) behind the real MSP
  client (in-process transport, real MSP bytes);
* the controller process's own loop (:class:`loadcam.control.loop.ControlLoop`) at
  ``control.rate_hz``, with in-memory bus ports;
* vision either ``render`` (the renderer and the tracker pipeline,
  :class:`loadcam.track.pipeline.Tracker`, on every frame)
  or ``model`` (the true load vector at the capture instant with ``MODEL_NOISE_RAD`` of
  angle noise per axis, for gain and cable-length studies); both run a few times faster
  than real time (a 12 s step in 3-4 s here). Either way the
  estimate reaches the controller ``camera.latency_ms`` after its capture.

What it does not exercise: Zenoh, the serial/TCP MSP transports and the processes' rate
keepers on the host clock. The report says which mode made it.
"""

from __future__ import annotations

import collections
import json
import math
from pathlib import Path
from typing import IO, Any

import msgspec
import numpy as np

from loadcam.bus import topics
from loadcam.config import Config
from loadcam.control.blackbox import BlackBox
from loadcam.control.loop import ControlLoop, MemoryPorts
from loadcam.control.recording import Recorder
from loadcam.msp.client import client_from_config
from loadcam.schema import Load
from loadcam.sim import logs, report, scenarios
from loadcam.sim.camera import make_renderer
from loadcam.sim.fc import FcClock, SimFlightController, SimTransport
from loadcam.sim.physics import swing_angles
from loadcam.sim.runner import SimError, StatusLine, run_meta
from loadcam.sim.scenarios import Scenario
from loadcam.sim.world import World
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

T0_NS = 1_000_000_000_000  # simulated CLOCK_MONOTONIC at t = 0 (any positive origin)
MODEL_NOISE_RAD = math.radians(0.3)
VISIONS = ("model", "render")


def run_fast(
    cfg: Config,
    scenario: Scenario,
    out_dir: Path,
    *,
    vision: str = "model",
    status: StatusLine | None = None,
    record: IO[str] | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` on the simulated clock (module docstring); returns its figures,
    recomputed from the logs written to ``out_dir``. ``record``: write what the control
    loop reads and sends there (:mod:`loadcam.control.recording`)."""
    if vision not in VISIONS:
        raise ValueError(f"vision must be one of {', '.join(VISIONS)}, got {vision!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    status = status or StatusLine()
    clock_ns = [T0_NS]
    # The FC's serial task answers one MSP command per run (fc.sim_serial_rate_hz), as in
    # the real-time runner; the MSP client's wait for a queued reply advances the FC's clock
    # (not the host's), so a tick's requests are answered in simulated time.
    fc_clock = FcClock(lambda: clock_ns[0] / 1e9)
    fc = SimFlightController(
        rcmap=cfg.control.rcmap, clock=fc_clock, msp_rate_hz=cfg.fc.sim_serial_rate_hz
    )
    bus = MemoryPorts(loopback=("vehicle/pose",))
    captures: list[dict[str, Any]] = []
    truth_log = logs.CsvLog(out_dir / "truth.csv", logs.TRUTH_COLUMNS)
    track_log = logs.CsvLog(out_dir / "track.csv", logs.TRACK_COLUMNS)
    world = World(cfg, fc, bus, truth_log=truth_log, capture_sink=captures.append)
    world.t0_ns = world.t_start_ns = T0_NS
    rng = np.random.default_rng(cfg.sim.seed + 1)
    latency_ns = round(cfg.camera.latency_ms * 1e6)
    render = tracker = None
    if vision == "render":
        render = make_renderer(cfg)
        tracker = Tracker(cfg, live=True)

    client = client_from_config(cfg, SimTransport(fc, sleep=fc_clock.sleep))
    # the controller's own black box, as the real-time runner's controller writes it
    blackbox = BlackBox(out_dir / "blackbox", flush_s=1.0) if cfg.blackbox.enabled else None
    rec = None if record is None else Recorder(bus, client, record)
    loop = ControlLoop(
        cfg,
        bus if rec is None else rec.inputs,
        bus,
        client if rec is None else rec.fc,
        lambda: clock_ns[0],
        blackbox=blackbox,
        fc_name="sim (in process)",
    )
    period_ns = round(1e9 / cfg.control.rate_hz)
    next_ctrl_ns = T0_NS
    pending: collections.deque[tuple[int, Load]] = collections.deque()
    meta = run_meta(
        scenario,
        cfg,
        world,
        driver=f"fast ({vision} vision, simulated clock, in-process ControlLoop)",
    )
    if loop.step_cfg.estimate is not None:
        meta["swing_fallback"] = loop.step_cfg.estimate.describe()
    counts = collections.Counter[str]()

    def see(req: dict[str, Any]) -> Load:
        """What the tracker publishes for one capture."""
        if tracker is not None and render is not None:
            frame = Frame(
                render(req),
                req["seq"],
                req["t_capture_ns"],
                attitude=req["attitude_measured"],
                gimbal_rad=req["gimbal_rad"],
            )
            return tracker.process(
                frame, req["attitude_measured"], now_ns=req["t_capture_ns"] + latency_ns
            )
        lv = np.asarray(req["load_ned_m"], dtype=float)
        sn, se = swing_angles(lv)
        sn += float(rng.normal(0.0, MODEL_NOISE_RAD))
        se += float(rng.normal(0.0, MODEL_NOISE_RAD))
        v = np.array([math.tan(se), math.tan(sn), 1.0])
        est = cfg.load.cable_length_m * v / float(np.linalg.norm(v))
        return Load(
            seq=req["seq"],
            t_capture_ns=req["t_capture_ns"],
            valid=True,
            pixel=None,  # model vision measures no image
            area_px=0.0,
            load_ned_m=(float(est[0]), float(est[1]), float(est[2])),
            swing_rad=(sn, se),
            latency_ms=cfg.camera.latency_ms,
            reason="ok",
        )

    def control_tick(now_ns: int) -> None:
        while pending and pending[0][0] <= now_ns:
            rx_ns, msg = pending.popleft()
            sw = msg.swing_rad or (math.nan, math.nan)
            track_log.write(
                {
                    "t_rx_ns": rx_ns,
                    "seq": msg.seq,
                    "t_capture_ns": msg.t_capture_ns,
                    "valid": msg.valid,
                    "swing_n_rad": sw[0],
                    "swing_e_rad": sw[1],
                    "latency_ms": msg.latency_ms,
                }
            )
            bus.deliver("load", rx_ns, msgspec.structs.replace(msg, t_ns=rx_ns))
        out = loop.tick(now_ns)
        if rec is not None:
            rec.end_tick(now_ns)
        counts[f"mode_{out.mode}"] += 1

    def advance() -> None:
        nonlocal next_ctrl_ns
        world.tick()
        clock_ns[0] = world.host_ns(world.state.t_s)
        for req in captures:
            pending.append((req["t_capture_ns"] + latency_ns, see(req)))
        captures.clear()
        if clock_ns[0] >= next_ctrl_ns:
            next_ctrl_ns += period_ns
            control_tick(clock_ns[0])
        s = world.state
        status.show(
            f"[{scenario.name} fast] t={s.t_s:5.1f}s phase={world.controls.phase:<9} "
            f"swing={math.degrees(math.atan2(math.hypot(*s.load_vector[:2]), s.load_vector[2])):5.1f}° "
            f"mode={loop.state.mode} fc={'ARMED' if world.armed else 'disarmed'}"
        )

    steps = scenarios.script(scenario, world.start_ned_m, cfg.control.traj_lead_in_s)
    # a moment of RC so the flight controller sees a receiver before the script starts
    for _ in range(round(0.5 * cfg.sim.physics_hz)):
        advance()
    try:
        action = next(steps)
        while True:
            if isinstance(action, scenarios.Put):
                try:
                    msg = topics.message(action.topic, {**action.fields, "t_ns": clock_ns[0]})
                    bus.command(action.topic, clock_ns[0], msg)
                except topics.MessageError as exc:
                    counts[exc.reason] += 1
            elif isinstance(action, scenarios.WaitUntil):
                deadline = world.t_s + action.timeout_s
                while not world.reached(action):
                    if action.timeout_s > 0 and world.t_s > deadline:
                        if not action.fail:
                            break
                        raise SimError(
                            f"{action.label}: not reached within {action.timeout_s:.0f} s "
                            "(simulated)"
                        )
                    advance()
            elif isinstance(action, scenarios.Control):
                setattr(world.controls, action.name, action.value)
            elif isinstance(action, scenarios.Mark):
                meta[action.name] = world.t_s
                if action.name == "t_release_s":
                    meta["t_release_ns"] = world.host_ns(world.state.t_s)
            try:
                action = steps.send(world.t_s)
            except StopIteration:
                break
    finally:
        status.done()
        truth_log.close()
        track_log.close()
        if blackbox is not None:
            blackbox.close()
        meta["counters"] = {
            **world.counters.__dict__,
            "controller": {**loop.counters.values, **counts},
            "fc": dict(fc.counters),
        }
        meta["slack_steps"] = world.counters.slack_steps
        (out_dir / "scenario.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return report.scenario_figures(out_dir)
