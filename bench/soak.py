"""Soak: fly the simulated drone for N minutes and watch memory and the black box.

    .venv/bin/python bench/soak.py                  # 30 minutes
    .venv/bin/python bench/soak.py --minutes 2      # a short run
    .venv/bin/python bench/soak.py --minutes 2 --json soak.json --out /tmp/soak

What runs: the simulated world in this process (physics, simulated FC on MSP/TCP, camera
frames on Zenoh), and the real ``loadcam track`` (``zenoh:`` camera) and ``loadcam control``
as two OS processes, exactly as ``loadcam sim`` starts them. The vehicle takes off, switches
to ``swing_free_loiter`` and steps its setpoint 0.5 m north and back every
``--step-every`` seconds, so the load keeps swinging and the swing term keeps working
(when a failsafe or anything else drops it to position hold, it is put back into
``swing_free_loiter`` at the next step; every mode change is counted from the black box).

Measured:

* resident memory (``VmRSS`` from ``/proc/PID/status``) of the tracker, the controller,
  this process (the world) and the simulator's render process when there is one, every
  ``--sample-s`` seconds; growth from the end of the warm-up (a quarter of the run, at least
  1 minute, at most 2 minutes or half the run) to the end, and the least-squares slope in MB/h;
* black-box rows: the controller writes one row per loop; the number of rows stamped up to
  its last ``status`` message must equal the ``loops`` counter in that message (no row lost),
  stamps must increase across all rotated files (``blackbox.max_bytes`` is set small so it
  rotates), and at most one torn line (the SIGINT at the end) is allowed.

Exit status 1 when a process died, a black-box row was lost, the vehicle never flew, or a
process grew more than ``--max-growth-mb`` (5 MB) after the warm-up. CI runs the 2-minute
version after ``make test`` (`.ci/run`).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from loadcam import schema
from loadcam.config import Config, load_config, to_dict

VID = "soak"
MB = 1024 * 1024


def rss_bytes(pid: int) -> int | None:
    """VmRSS of a process in bytes, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return None


def spawn(name: str, argv: list[str], out: Path) -> subprocess.Popen[bytes]:
    with (out / f"{name}.log").open("wb") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "loadcam", *argv],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            start_new_session=True,
        )


def stop(proc: subprocess.Popen[bytes]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(timeout=5)


def growth(samples: list[tuple[float, int]], warmup_s: float) -> dict[str, Any]:
    """RSS growth after the warm-up: first, last, delta (MB) and the slope (MB/h)."""
    after = [(t, r) for t, r in samples if t >= warmup_s] or samples
    if not after:
        return {"samples": 0}
    t = np.array([s[0] for s in after])
    r = np.array([s[1] for s in after], dtype=float) / MB
    slope = float(np.polyfit(t, r, 1)[0] * 3600) if len(after) >= 3 and np.ptp(t) > 0 else math.nan
    return {
        "samples": len(after),
        "start_mb": round(float(r[0]), 1),
        "end_mb": round(float(r[-1]), 1),
        "max_mb": round(float(r.max()), 1),
        "growth_mb": round(float(r[-1] - r[0]), 2),
        "slope_mb_per_h": round(slope, 2),
    }


def check_blackbox(folder: Path, last_status: dict[str, Any] | None) -> dict[str, Any]:
    from loadcam.control.blackbox import read_log

    files = sorted(folder.glob("control-*.csv"))
    out: dict[str, Any] = {"files": len(files), "rows": 0, "torn_lines": 0, "ok": False}
    if not files:
        out["problem"] = "no black-box file"
        return out
    stamps: list[int] = []
    events: dict[str, int] = {}
    for f in files:
        log = read_log(f)
        out["torn_lines"] += log.torn_lines
        stamps.extend(int(r["t_ns"]) for r in log.rows)
        for r in log.rows:
            for e in filter(None, r.get("events", "").split("|")):
                events[e] = events.get(e, 0) + 1
    out["events"] = events
    out["rows"] = len(stamps)
    backwards = sum(1 for a, b in itertools.pairwise(stamps) if b <= a)
    out["non_increasing_stamps"] = backwards
    if stamps:
        gaps = np.diff(np.array(stamps)) / 1e6
        out["max_gap_ms"] = round(float(gaps.max()), 1) if len(gaps) else 0.0
    if last_status is None:
        out["problem"] = "no status message from the controller"
        return out
    loops = int(last_status["counters"]["loops"])
    t_status = int(last_status["t_ns"])
    rows_until = sum(1 for s in stamps if s <= t_status)
    out["loops_at_last_status"] = loops
    out["rows_until_last_status"] = rows_until
    out["rows_lost"] = loops - rows_until
    out["ok"] = rows_until == loops and backwards == 0 and out["torn_lines"] <= 1
    if not out["ok"]:
        out["problem"] = "rows lost, out of order or torn"
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="length of the flight (default 30)")
    ap.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    ap.add_argument(
        "--out", metavar="DIR", default="soak_out", help="logs, black box (default soak_out)"
    )
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ap.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period")
    ap.add_argument("--step-every", type=float, default=20.0, help="setpoint step period, s")
    ap.add_argument(
        "--max-growth-mb",
        type=float,
        default=5.0,
        help="fail when a process's resident memory grows more than this after warm-up",
    )
    args = ap.parse_args()
    if not args.minutes > 0:
        print("soak: --minutes must be > 0", file=sys.stderr)
        return 2

    from loadcam.bus.session import Bus, open_session
    from loadcam.sim import camera as sim_camera
    from loadcam.sim.fc import SimFlightController
    from loadcam.sim.runner import child_config, free_port
    from loadcam.sim.world import World

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # The black-box check counts every CSV under OUT/blackbox: logs of an earlier run there
    # would be counted as this run's rows, so refuse rather than mix them.
    if any((out / "blackbox").glob("*.csv")):
        print(
            f"soak: {out / 'blackbox'} already holds black-box logs of an earlier run; "
            "give a fresh --out",
            file=sys.stderr,
        )
        return 2
    base = load_config(args.config) if args.config else Config()
    base = dataclasses.replace(base, vehicle=dataclasses.replace(base.vehicle, id=VID))
    zenoh_port = free_port()
    fc = SimFlightController(rcmap=base.control.rcmap)
    fc_port = fc.serve_tcp("127.0.0.1", 0)
    cfg = child_config(base, zenoh_port, fc_port, out)
    # The simulated FC has no pilot radio: sticks come from the bus (as in `loadcam sim`);
    # small black-box files so that rotation is exercised.
    cfg = dataclasses.replace(
        cfg,
        control=dataclasses.replace(cfg.control, manual_source="bus"),
        blackbox=dataclasses.replace(cfg.blackbox, max_bytes=2_000_000, keep_files=10_000),
    )
    cfg_path = out / "config.yaml"
    cfg_path.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    bus = Bus(open_session(cfg.bus, listen=[endpoint], connect=[]), VID)
    render_proc: Any = None
    if hasattr(sim_camera, "RenderProcess"):  # frames rendered in a child process
        sys.setswitchinterval(0.001)
        render_proc = sim_camera.RenderProcess(cfg)
        world = World(cfg, fc, bus, camera=render_proc)
    else:
        world = World(cfg, fc, bus, render=sim_camera.make_renderer(cfg))  # type: ignore[call-arg]
    statuses = bus.queue("status", maxsize=4096)
    control_state = bus.latest("control/state")
    last_control_status: dict[str, Any] | None = None
    samples: dict[str, list[tuple[float, int]]] = {"track": [], "control": [], "soak": []}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    died: dict[str, int] = {}
    flew = False
    duration_s = args.minutes * 60
    # The render process fills its caches for about a minute (seen: +9.5 MB between 30 s and
    # 2 min, then flat over 4 min), so the warm-up is never shorter than that.
    warmup_s = min(max(duration_s / 4, 60.0), 120.0, duration_s / 2)
    t0 = time.monotonic()

    def elapsed() -> float:
        return time.monotonic() - t0

    def poll_status() -> None:
        nonlocal last_control_status
        for item in statuses.drain():
            if item.msg is not None and item.msg.process == "control":
                last_control_status = schema.to_dict(item.msg)

    def wait_for(cond: Any, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            poll_status()
            if time.monotonic() > deadline:
                raise RuntimeError(f"soak: {what} within {timeout_s:.0f} s (logs in {out})")
            time.sleep(0.05)

    try:
        world.start()
        procs["track"] = spawn(
            "track",
            ["track", "--config", str(cfg_path), "--source", f"zenoh:loadcam/{VID}/camera/frame"],
            out,
        )
        procs["control"] = spawn(
            "control", ["control", "--config", str(cfg_path), "--fc", cfg.fc.url], out
        )
        wait_for(lambda: control_state.get() is not None, 60, "no control/state")
        start = world.start_ned_m
        bus.publish("control/mode", {"mode": "position_hold"})
        bus.publish("control/arm", {"arm": True})
        wait_for(lambda: world.armed, 30, "the simulated FC did not arm")
        time.sleep(0.5)
        bus.publish("control/setpoint", {"pos_ned_m": list(start)})
        world.controls.held = False
        wait_for(
            lambda: (
                float(np.linalg.norm(world.snapshot()[0].vehicle_pos - np.asarray(start))) < 0.3
            ),
            60,
            "the vehicle did not reach its start point",
        )
        flew = True
        bus.publish("control/mode", {"mode": "swing_free_loiter"})
        print(f"soak: flying for {args.minutes:g} min (bus {endpoint}, logs in {out})", flush=True)
        t_fly = elapsed()
        next_sample = next_step = next_print = elapsed()
        north = False
        while elapsed() - t_fly < duration_s:
            now = elapsed()
            poll_status()
            for name, p in procs.items():
                code = p.poll()
                if code is not None and name not in died:
                    died[name] = code
                    print(f"soak: loadcam {name} exited with {code}", file=sys.stderr, flush=True)
            if died:
                break
            if now >= next_sample:
                next_sample += args.sample_s
                for name, p in procs.items():
                    r = rss_bytes(p.pid)
                    if r is not None:
                        samples[name].append((now - t_fly, r))
                r = rss_bytes(os.getpid())
                if r is not None:
                    samples["soak"].append((now - t_fly, r))
                pid = getattr(getattr(render_proc, "_proc", None), "pid", None)
                r = rss_bytes(pid) if pid else None
                if r is not None:
                    samples.setdefault("render", []).append((now - t_fly, r))
            if now >= next_step:
                next_step += args.step_every
                cs = control_state.get()
                mode = schema.to_dict(cs).get("mode") if cs is not None else None
                if mode == "position_hold":  # dropped out (e.g. a failsafe): back to the test mode
                    bus.publish("control/mode", {"mode": "swing_free_loiter"})
                north = not north
                sp = [start[0] + (0.5 if north else 0.0), start[1], start[2]]
                bus.publish("control/setpoint", {"pos_ned_m": sp})
            if now >= next_print:
                next_print += 30.0
                rss = ", ".join(f"{n} {s[-1][1] / MB:.0f} MB" for n, s in samples.items() if s)
                cs_msg = control_state.get()
                cs = schema.to_dict(cs_msg) if cs_msg is not None else {}
                print(
                    f"  {now - t_fly:6.0f} s  mode {cs.get('mode', '-')}  RSS {rss}  "
                    f"frames {world.counters.frames_sent}",
                    flush=True,
                )
            time.sleep(0.05)
    except RuntimeError as exc:
        print(str(exc), file=sys.stderr)
    finally:
        poll_status()
        final_status = last_control_status
        bus.publish("control/arm", {"arm": False})
        time.sleep(0.3)
        codes = {name: stop(p) for name, p in procs.items()}
        world.stop()
        if render_proc is not None:
            render_proc.close()
        bus.close()
        fc.close()

    bb = check_blackbox(out / "blackbox", final_status)
    result = {
        "minutes": args.minutes,
        "flew": flew,
        "died": died,
        "exit_codes": codes,
        "rss": {name: growth(s, warmup_s) for name, s in samples.items()},
        "warmup_s": warmup_s,
        "blackbox": bb,
        "frames_sent": world.counters.frames_sent,
    }
    grown = {
        name: g["growth_mb"]
        for name, g in result["rss"].items()
        if g.get("growth_mb") is not None and g["growth_mb"] > args.max_growth_mb
    }
    result["rss_over_limit"] = grown
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    for name, mb in grown.items():
        print(f"soak: {name} grew {mb} MB after warm-up (limit {args.max_growth_mb} MB)")
    return 0 if flew and not died and bb["ok"] and not grown else 1


if __name__ == "__main__":
    raise SystemExit(main())
