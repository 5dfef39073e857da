"""Tracker frame rate and controller loop rate under a flood of bad and hostile commands,
each against its own no-flood rate measured in the same run (issue 7).

    .venv/bin/python bench/flood.py [--seconds 5] [--rate 10000] [--rounds 2] [--only track]

Phase ``track``: starts ``loadcam track --source sim?fast=1`` (synthetic frames as fast as
the tracker takes them, so its frame rate is its throughput) and floods ``config/detect``
with malformed JSON and out-of-range detect sections. Phase ``control``: starts
``loadcam control --fc sim`` (the in-process simulated flight controller, loop at
``control.rate_hz``, ``--control-hz`` to change it) and floods ``control/mode`` with
malformed JSON, unknown modes and valid mode changes. The flood goes at ``--rate``
messages/s with congestion control BLOCK, so none is lost on the way.

Each phase alternates windows without and with the flood (no flood, flood, no flood, ...)
so the drifts of a shared machine hit both alike; a window's rate is the change of the
process's ``status`` counter (``frames`` / ``loops``) between the first and the last status
received in it, divided by their receive times. Prints each window, then one JSON line per
phase: the medians, their ratio flood / no-flood and whether every message sent was counted
(track: a bus drop of any reason or ``config_rejected``; control: a bus drop other than
``queue_full`` or a message received). The flood sender runs on the same machine and takes
CPU from the process under test: only the ratio within one run means something.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
import zenoh

from loadcam.bus.session import Bus, LatestSlot, open_session
from loadcam.config import BusConfig
from loadcam.schema import to_dict

VID = "flood"
BAD: list[bytes] = [
    b"{",
    b"not json",
    b"[1, 2]",
    b'{"schema": 2, "t_ns": 1}',
    b'{"schema": 1, "min_area_px": 5}',
    b'{"schema": 1, "t_ns": 1, "min_area_px": NaN}',
]
HOSTILE: list[dict[str, Any]] = [
    {"hsv_lo": [0, 300, 0]},
    {"min_area_px": -1},
    {"kernel_px": 1_000_000},
    {"evil": 1},
]
HOSTILE_MODES: list[dict[str, Any]] = [
    {"mode": "hover"},
    {"mode": 1},
    {"mode": "swing_free_trajectory"},  # valid, but no trajectory was sent
    {"mode": "position_hold"},  # valid, but disarmed and without a pose
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def batch_of(hostile: list[dict[str, Any]]) -> list[bytes]:
    return [*BAD, *(json.dumps({"schema": 1, "t_ns": 1, **h}).encode() for h in hostile)]


def track_counts(status: dict[str, Any]) -> tuple[int, int]:
    """(frames processed, config/detect messages counted: bus drops or rejected)."""
    c = status.get("counters", {})
    rejected = int(c.get("config_rejected", 0)) + sum(
        int(v) for v in c.get("bus", {}).get("dropped", {}).values()
    )
    return int(c.get("frames", 0)), rejected


def control_counts(status: dict[str, Any]) -> tuple[int, int]:
    """(loops run, control/mode messages counted: dropped by the bus or received)."""
    c = status.get("counters", {})
    bus = c.get("bus", {})
    dropped = bus.get("dropped", {})
    # queue_full drops messages already counted as received.
    counted = int(bus.get("rx", 0)) + sum(int(v) for k, v in dropped.items() if k != "queue_full")
    return int(c.get("loops", 0)), counted


Counts = Callable[[dict[str, Any]], tuple[int, int]]


def snapshot(slot: LatestSlot, counts: Counts) -> tuple[int, int, int]:
    """(receive time ns of the newest status, its work counter, its counted messages)."""
    item = slot.get_received()
    if item is None or item.msg is None:
        return 0, 0, 0
    work, counted = counts(to_dict(item.msg))
    return item.t_rx_ns, work, counted


def run_phase(
    name: str,
    cmd: list[str],
    hostile: list[dict[str, Any]],
    topic: str,
    counts: Counts,
    args: argparse.Namespace,
    extra_cfg: dict[str, Any],
) -> dict[str, Any]:
    port = free_port()
    tmp = Path(tempfile.mkdtemp(prefix=f"loadcam-flood-{name}-"))
    cfg = tmp / "vehicle.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "vehicle": {"id": VID},
                "bus": {"listen": [f"tcp/127.0.0.1:{port}"], "status_hz": 10.0},
                **extra_cfg,
            }
        )
    )
    log_path = tmp / f"{name}.log"
    log = log_path.open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", *cmd, "--config", str(cfg)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    bus = Bus(open_session(BusConfig(), listen=[], connect=[f"tcp/127.0.0.1:{port}"]), VID)
    status = bus.latest("status")
    try:
        deadline = time.monotonic() + 60
        while not snapshot(status, counts)[1]:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise SystemExit(f"flood: {name} did not start (log {log_path})")
            time.sleep(0.1)
        print(
            f"flood: {name} up on tcp/127.0.0.1:{port}; windows of {args.seconds:g} s", flush=True
        )
        time.sleep(3.0)  # warm-up (the tracker: first detections, ROI tracking)
        pub = bus.session.declare_publisher(
            f"loadcam/{VID}/{topic}", congestion_control=zenoh.CongestionControl.BLOCK
        )
        batch = batch_of(hostile)

        def window(flood: bool) -> tuple[float, int, int]:
            time.sleep(0.3)  # a status from inside the window
            t0_rx, w0, c0 = snapshot(status, counts)
            t0 = time.monotonic()
            sent = 0
            while (now := time.monotonic()) - t0 < args.seconds:
                if flood and sent < (now - t0) * args.rate:
                    for p in batch:
                        pub.put(p)
                    sent += len(batch)
                else:
                    time.sleep(0.001)
            t1_rx, w1, _ = snapshot(status, counts)
            time.sleep(0.5)  # let the last rejections arrive
            c1 = snapshot(status, counts)[2]
            rate = (w1 - w0) * 1e9 / (t1_rx - t0_rx) if t1_rx > t0_rx else 0.0
            return rate, sent, c1 - c0

        base: list[float] = []
        flooded: list[float] = []
        sent_total = 0
        counted_start = snapshot(status, counts)[2]
        for i in range(2 * args.rounds + 1):
            flood = i % 2 == 1
            rate, sent, counted = window(flood)
            (flooded if flood else base).append(rate)
            sent_total += sent
            extra = f"  ({sent / args.seconds:.0f} msg/s sent, {counted} counted)" if flood else ""
            label = "flood   " if flood else "no flood"
            unit = "frames/s" if name == "track" else "loops/s"
            print(f"  {name:7s} {label}  {rate:8.1f} {unit}{extra}", flush=True)
        pub.undeclare()
        deadline = time.monotonic() + 10
        while (
            snapshot(status, counts)[2] - counted_start < sent_total and time.monotonic() < deadline
        ):
            time.sleep(0.1)
        last_msg = status.get()
        last = to_dict(last_msg) if last_msg is not None else {}
        counted_total = snapshot(status, counts)[2] - counted_start
        b, f = statistics.median(base), statistics.median(flooded)
        return {
            "phase": name,
            "no_flood": [round(x, 1) for x in base],
            "flood": [round(x, 1) for x in flooded],
            "no_flood_median": round(b, 1),
            "flood_median": round(f, 1),
            "ratio_flood_vs_no_flood": round(f / b, 3) if b else None,
            "flood_msgs_sent": sent_total,
            "flood_msgs_counted": counted_total,
            "all_counted": counted_total == sent_total,
            "bus_dropped": last.get("counters", {}).get("bus", {}).get("dropped", {}),
            **({"overruns": last.get("overruns")} if name == "control" else {}),
        }
    finally:
        bus.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="length of each window")
    ap.add_argument("--rate", type=float, default=10_000.0, help="flood messages per second")
    ap.add_argument("--rounds", type=int, default=2, help="flood windows (between no-flood ones)")
    ap.add_argument("--only", choices=("track", "control"), help="run one phase only")
    ap.add_argument(
        "--control-hz", type=float, help="controller loop rate (default: control.rate_hz)"
    )
    args = ap.parse_args()
    total_s = 10.0 + (2 * args.rounds + 1) * (args.seconds + 1.0) + 30.0
    phases = {
        "track": lambda: run_phase(
            "track",
            ["track", "--source", "sim?fast=1"],
            HOSTILE,
            "config/detect",
            track_counts,
            args,
            {},
        ),
        "control": lambda: run_phase(
            "control",
            ["control", "--fc", "sim", "--duration", f"{total_s:g}", "--no-blackbox", "--quiet"],
            HOSTILE_MODES,
            "control/mode",
            control_counts,
            args,
            {"control": {"rate_hz": args.control_hz}} if args.control_hz else {},
        ),
    }
    for name, phase in phases.items():
        if args.only in (None, name):
            print(json.dumps(phase()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
