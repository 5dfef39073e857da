"""``loadcam bench bus``: frame-in to message-received latency across processes over Zenoh.

Two processes on loopback: this one runs the real tracker service
(:class:`loadcam.track.service.TrackService`: attitude lookup, the tracker, ``load``
encode + publish) on 640×480 frames of ``recorded_frames/swing``, paced at 200 frames/s; a
subscriber subprocess (``python -m loadcam.benchmarks.bus --subscriber``) receives every
``load`` message through :class:`loadcam.bus.session.Bus` (decode and validation included)
and stamps it on CLOCK_MONOTONIC (same host, so the clocks agree).

Figures:

* ``loadcam.overhead_ms`` p50/p99: (received − frame in) − detection time, i.e. what the
  bus glue, codec and transport add beyond the tracker's own work (targets: p50 ≤ 1 ms,
  p99 ≤ 3 ms);
* ``baseline.latency_ms`` p50/p99: the same frames through the bare tracker, then a raw
  Zenoh put of a payload of the same size (no service, codec or validation), measured the
  same way (received − frame in − detection) by the same subscriber, same run, same rate;
  ``ratio_p50``/``ratio_p99`` = loadcam overhead / baseline;
* ``loadcam.lost``: sequence gaps at the subscriber while sustaining 200 frames/s (target:
  0), and the rate actually achieved (the tracker may not keep up on a loaded machine: then
  it is reported, not hidden).
"""

from __future__ import annotations

import argparse
import json
import socket
import struct
import subprocess
import sys
import threading
from typing import Any

import msgspec

from loadcam.benchmarks import recording
from loadcam.bus import topics
from loadcam.bus.session import Bus, open_session
from loadcam.capture import open_source
from loadcam.config import BusConfig, load_config
from loadcam.schema import Load
from loadcam.timing import RateKeeper, now_ns
from loadcam.track.pipeline import Tracker
from loadcam.track.service import TrackService, percentile
from loadcam.types import Frame

RATE_HZ = 200.0
WARMUP = 20  # first messages of each kind, not measured
RAW_KEY = "loadcam_bench/raw"
END_KEY = "loadcam_bench/end"


class StampedLoad(Load, frozen=True, kw_only=True, omit_defaults=True):
    """A ``load`` message that also carries when the frame came in and how long detection
    took (extra fields: other readers ignore them)."""

    bench_t_in_ns: int
    bench_detect_ns: int


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(values: list[float], q: float) -> float | None:

    return percentile(values, q)


# --------------------------------------------------------------------------- the subscriber


def _subscriber(connect: str, vehicle: str, raw_n: int, load_n: int, timeout_s: float) -> int:
    """Receive ``raw_n`` raw samples and ``load_n`` load messages; print what arrived."""
    import zenoh

    bus = Bus(open_session(BusConfig(listen=[], connect=[connect])), vehicle)
    raw: list[tuple[int, int, int]] = []  # (t_in, detect_ns, t_rx)
    load: list[tuple[int, int, int, int]] = []  # (seq, t_in, detect_ns, t_rx)
    done = threading.Event()

    def on_raw(sample: zenoh.Sample) -> None:
        t_rx = now_ns()
        t_in, det = struct.unpack_from("<qq", sample.payload.to_bytes())
        if det >= 0:  # not a warm-up put
            raw.append((t_in, det, t_rx))

    def on_load(sample: zenoh.Sample) -> None:
        m = topics.decode("load", sample.payload.to_bytes(), StampedLoad)
        t_rx = now_ns()  # after decode and validation: the message as a consumer gets it
        seq = m.seq - WARMUP
        if seq >= 0:  # not a warm-up frame
            load.append((seq, m.bench_t_in_ns, m.bench_detect_ns, t_rx))
        if len(load) >= load_n:
            done.set()

    bus.subscribe_raw(RAW_KEY, on_raw)
    bus.subscribe_raw(END_KEY, lambda _s: done.set())
    bus.subscribe_raw(bus.key("load"), on_load)
    print("ready", flush=True)
    done.wait(timeout_s)
    bus.close()
    json.dump({"raw": raw, "load": load, "counters": bus.counters.snapshot()}, sys.stdout)
    print(flush=True)
    return 0


# --------------------------------------------------------------------------- the publisher


def _frames(n_distinct: int) -> list[Any]:

    swing = recording("swing")
    cfg = load_config(swing / "config.yaml")
    src = open_source(f"frames:{swing}", cfg, on_error=None)
    frames = []
    for f in src:
        frames.append(f)
        if len(frames) >= n_distinct:
            break
    src.close()
    return frames


def run(quick: bool = False) -> dict[str, Any]:

    n = 400 if quick else 2000
    n_raw = 300 if quick else 1000
    cfg = load_config(recording("swing") / "config.yaml")
    vid = cfg.vehicle.id
    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    bus = Bus(open_session(BusConfig(listen=[endpoint])), vid)

    class StampedTracker(Tracker):
        """The real tracker; the message also carries when the frame came in and how long
        detection took (extra fields: readers ignore them)."""

        t_in_ns = 0

        def process(self, frame: Frame, *args: Any, **kwargs: Any) -> Load:
            t0 = now_ns()
            msg = super().process(frame, *args, **kwargs)
            fields = msgspec.structs.asdict(msg)
            fields.update(bench_t_in_ns=self.t_in_ns, bench_detect_ns=now_ns() - t0)
            return StampedLoad(**fields)

    tracker = StampedTracker(cfg, live=True)
    service = TrackService(cfg, bus, tracker, preview_hz=0.0)
    sub = subprocess.Popen(
        [sys.executable, "-m", "loadcam.benchmarks.bus", "--subscriber", "--connect", endpoint,
         "--vehicle", vid, "--raw", str(n_raw), "--load", str(n), "--timeout", str(60 + n / 50)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert sub.stdout is not None
        if sub.stdout.readline().strip() != "ready":
            raise RuntimeError("bench bus: the subscriber did not start")
        raw_pub = bus.session.declare_publisher(RAW_KEY, express=True)
        load_flag = bus.matching("load")
        deadline = now_ns() + 10_000_000_000
        while not (load_flag and _matching(raw_pub)) and now_ns() < deadline:
            load_flag.wait(0.05)
        if not load_flag:
            raise RuntimeError("bench bus: the subscriber never matched")
        frames = _frames(60)
        size = len(topics.encode("load", tracker.process(frames[0])))
        tracker.reset()

        # Baseline: the same frames through the bare tracker, then a raw Zenoh put of the
        # same size (no service, no codec, no validation), same rate, same subscriber.
        print(
            f"bus: baseline, {n_raw} frames, bare tracker + raw Zenoh put of {size} B "
            f"at {RATE_HZ:g}/s",
            flush=True,
        )
        bare = Tracker(cfg, live=True)
        pad = b"x" * max(0, size - 16)
        for _ in range(WARMUP):  # first puts on a key set up routes; not measured
            raw_pub.put(struct.pack("<qq", now_ns(), -1) + pad)
            threading.Event().wait(1.0 / RATE_HZ)
        keeper = RateKeeper(RATE_HZ)
        base_t = now_ns()
        for i in range(n_raw):
            src = frames[i % len(frames)]
            t_in = now_ns()
            bare.process(Frame(src.image, i, base_t + i * 5_000_000, src.attitude, src.gimbal_rad))
            det = now_ns() - t_in
            raw_pub.put(struct.pack("<qq", t_in, det) + pad)
            keeper.keep_time()

        # loadcam: frames through the tracker service, paced at 200 frames/s.
        print(
            f"bus: loadcam, {n} frames 640x480 through the tracker service at {RATE_HZ:g}/s",
            flush=True,
        )
        keeper = RateKeeper(RATE_HZ)
        base_t = now_ns()
        t_start = 0
        for i in range(n + WARMUP):
            if i == WARMUP:
                t_start = now_ns()
            src = frames[i % len(frames)]
            frame = Frame(src.image, i, base_t + i * 5_000_000, src.attitude, src.gimbal_rad)
            tracker.t_in_ns = now_ns()
            service.handle(frame)
            keeper.keep_time()
        elapsed_s = (now_ns() - t_start) / 1e9
        threading.Event().wait(0.5)  # let the last messages land, then say "end"
        bus.session.put(END_KEY, b"end")
        out, _ = sub.communicate(timeout=60 + n / 50)
        raw_pub.undeclare()
    finally:
        if sub.poll() is None:
            sub.kill()
        bus.close()
    got = json.loads(out)
    raw_lat = [(rx - t_in - det) / 1e6 for t_in, det, rx in got["raw"]]
    seqs = sorted({s for s, *_ in got["load"]})
    lost = n - len(seqs)
    overhead = [(rx - t_in - det) / 1e6 for _, t_in, det, rx in got["load"]]
    e2e = [(rx - t_in) / 1e6 for _, t_in, _, rx in got["load"]]
    detect_ms = [det / 1e6 for *_, det, _ in got["load"]]
    result: dict[str, Any] = {
        "frames": n,
        "payload_bytes": size,
        "rate_target_hz": RATE_HZ,
        "baseline": {
            "n": len(raw_lat),
            "lost": n_raw - len(raw_lat),
            "latency_ms": {"p50": _pct(raw_lat, 50), "p99": _pct(raw_lat, 99)},
        },
        "loadcam": {
            "n": len(got["load"]),
            "lost": lost,
            "rate_hz": n / elapsed_s,
            "overruns": keeper.overruns,
            "overhead_ms": {"p50": _pct(overhead, 50), "p99": _pct(overhead, 99)},
            "end_to_end_ms": {"p50": _pct(e2e, 50), "p99": _pct(e2e, 99)},
            "detect_ms": {"p50": _pct(detect_ms, 50), "p99": _pct(detect_ms, 99)},
            "subscriber_counters": got["counters"],
        },
    }
    o, b = result["loadcam"]["overhead_ms"], result["baseline"]["latency_ms"]
    if o["p50"] is not None and b["p50"]:
        result["ratio_p50"] = o["p50"] / b["p50"]
        result["ratio_p99"] = o["p99"] / b["p99"]
    result["targets"] = {
        "overhead_p50_le_1ms": o["p50"] is not None and o["p50"] <= 1.0,
        "overhead_p99_le_3ms": o["p99"] is not None and o["p99"] <= 3.0,
        "sustained_200fps_no_loss": lost == 0 and result["loadcam"]["rate_hz"] >= 0.98 * RATE_HZ,
    }
    _print(result)
    return result


def _matching(pub: Any) -> bool:
    status = pub.matching_status
    return bool(getattr(status, "matching", status))


def _print(r: dict[str, Any]) -> None:
    lc, bl = r["loadcam"], r["baseline"]

    def f(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    print(
        f"bus: baseline raw put   p50 {f(bl['latency_ms']['p50'])} ms  p99 {f(bl['latency_ms']['p99'])} ms"
        f"  ({bl['n']} received, {bl['lost']} lost)"
    )
    print(
        f"bus: loadcam overhead   p50 {f(lc['overhead_ms']['p50'])} ms  p99 {f(lc['overhead_ms']['p99'])} ms"
        f"  (end to end p50 {f(lc['end_to_end_ms']['p50'])} ms, detection p50 {f(lc['detect_ms']['p50'])} ms)"
    )
    print(
        f"bus: ratio to baseline  p50 {f(r.get('ratio_p50'))}  p99 {f(r.get('ratio_p99'))};"
        f"  {lc['n']} of {r['frames']} received, {lc['lost']} lost, {lc['rate_hz']:.1f} frames/s"
    )
    print(f"bus: targets {r['targets']}", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="bench bus subscriber (started by loadcam bench bus)")
    p.add_argument("--subscriber", action="store_true", required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--vehicle", required=True)
    p.add_argument("--raw", type=int, required=True)
    p.add_argument("--load", type=int, required=True)
    p.add_argument("--timeout", type=float, default=60.0)
    a = p.parse_args(argv)
    return _subscriber(a.connect, a.vehicle, a.raw, a.load, a.timeout)


if __name__ == "__main__":
    raise SystemExit(main())
