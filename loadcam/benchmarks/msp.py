"""``loadcam bench msp``: MSP round trips and control cycles per second against the
simulated FC over a real pty and real TCP loopback.

Figures per link: ATTITUDE round trips/s; pipelined control cycles/s (SET_RAW_RC and the
ATTITUDE request in one write, then both replies); the same-run baseline, a sequential
cycle (SET_RAW_RC, wait for its ack, then ATTITUDE, wait), and the ratio pipelined /
sequential. Bytes per cycle are counted on the wire in both directions, and from them the
highest cycle rate a 115200-baud UART allows (10 bits per byte: start, 8 data, stop):
stop-and-wait (a cycle's request and reply bytes in series, as ``cycle()`` runs) and the
full-duplex ceiling (the busier direction only). The FC runs in this same process (its
server thread competes with the client for the interpreter), so the loopback rates are a
floor; a pty does not pace bytes at its nominal baud rate, hence the computed UART
figures. Target: >= 1000 pipelined cycles/s on TCP loopback.

``serial_task``: the same pipelined cycle against the simulated FC with its model of the
firmware's serial task (one MSP command per run at ``serial_update_rate_hz``, Betaflight
``msp_serial.c``), alone and with the outdoor MSP pose read (MSP_MULTIPLE_MSP of RAW_GPS
and ALTITUDE) each cycle, beside the ceilings those rates allow: 2 and 3 commands per
cycle (docs/fc-setup.md §2c).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

from loadcam.msp.client import MspClient
from loadcam.msp.codec import Direction, MspFrame, MspParser, encode_frame
from loadcam.msp.messages import Cmd, MspAttitude, RcCommand
from loadcam.sim.fc import SimFlightController
from loadcam.types import Attitude

UART_BAUD = 115200
BITS_PER_BYTE = 10
TARGET_CYCLES_S = 1000.0
RC = RcCommand(1500, 1500, 1500, 1000, (1000, 1500, 1500, 1500))  # 8 channels, as usual


def _rate(n: int, fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t0)


def _bytes_per_cycle(client: MspClient, n: int) -> tuple[float, float]:
    before = client.counters
    for _ in range(n):
        client.cycle(RC)
    after = client.counters
    return (after["bytes_tx"] - before["bytes_tx"]) / n, (
        after["bytes_rx"] - before["bytes_rx"]
    ) / n


def _link_figures(name: str, url: str, n: int) -> dict[str, Any]:
    """Round trips, pipelined and sequential cycles, measured interleaved in batches (the
    machine is shared: a burst of load then hits all three alike); medians of the batch
    rates, and the median of the per-batch ratios pipelined / sequential."""
    batches = 10
    per = max(10, n // batches)
    with MspClient(url, timeout_s=0.5, retries=2) as c:
        for _ in range(50):  # warm up: connection, caches
            c.cycle(RC)

        def sequential() -> MspAttitude:
            c.set_raw_rc(RC)
            return c.attitude()

        rts, pipes, seqs = [], [], []
        for _ in range(batches):
            rts.append(_rate(per, c.attitude))
            pipes.append(_rate(per, lambda: c.cycle(RC)))
            seqs.append(_rate(per, sequential))
        tx, rx = _bytes_per_cycle(c, min(n, 200))
        counters = c.counters
    rt, piped, seq = statistics.median(rts), statistics.median(pipes), statistics.median(seqs)
    ratio = statistics.median(p / q for p, q in zip(pipes, seqs))
    fig = {
        "attitude_round_trips_s": round(rt, 1),
        "cycles_s_pipelined": round(piped, 1),
        "cycles_s_sequential_baseline": round(seq, 1),
        "pipelined_over_sequential": round(ratio, 3),
        "batches": batches,
        "requests_per_batch": per,
        "bytes_per_cycle_tx": tx,
        "bytes_per_cycle_rx": rx,
        "timeouts": counters["timeouts"],
        "bad_frames": counters["bad_checksum"] + counters["bad_crc"],
    }
    print(
        f"  {name:4s} ATTITUDE {rt:8.0f} round trips/s | cycles pipelined {piped:8.0f}/s, "
        f"sequential {seq:8.0f}/s (x{ratio:.2f}) | {tx:.0f} B out + {rx:.0f} B back per cycle",
        flush=True,
    )
    return fig


SERIAL_RATES_HZ = (100, 250, 500, 1000, 2000)


def _serial_task_figures(rates: tuple[int, ...], seconds: float) -> dict[str, Any]:
    """Cycles/s against the serial-task model at each rate, for ``seconds`` each."""
    out: dict[str, Any] = {}
    for rate in rates:
        fc = SimFlightController(msp_rate_hz=rate, rx_loss_s=60.0)
        try:
            port = fc.serve_tcp("127.0.0.1", 0)
            with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=0.5, retries=2) as c:
                c.api_version()

                def alone(c: MspClient = c) -> None:
                    c.cycle(RC)

                def with_pose(c: MspClient = c) -> None:
                    c.cycle(RC)
                    c.read_many((Cmd.RAW_GPS, Cmd.ALTITUDE))

                cycle = _rate_for(seconds, alone)
                pose = _rate_for(seconds, with_pose)
        finally:
            fc.close()
        out[str(rate)] = {
            "cycles_s": round(cycle, 1),
            "ceiling_cycles_s": rate / 2,
            "cycles_s_with_msp_pose": round(pose, 1),
            "ceiling_with_msp_pose": round(rate / 3, 1),
        }
        print(
            f"  serial task {rate:4d} Hz: {cycle:6.1f} cycles/s (ceiling {rate / 2:.0f}), "
            f"with the MSP pose {pose:6.1f}/s (ceiling {rate / 3:.0f})",
            flush=True,
        )
    return out


def _rate_for(seconds: float, fn: Callable[[], object]) -> float:
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def _codec_rate(n: int) -> float:
    """Encode + parse ATTITUDE reply frames in memory (no I/O): the codec's own ceiling."""
    parser = MspParser()
    frame = MspFrame(1, Direction.REPLY, 108, MspAttitude(15, -20, 270).encode())

    def one() -> None:
        parser.feed(encode_frame(frame))

    return _rate(n, one)


def run(quick: bool = False) -> dict[str, Any]:
    n = 300 if quick else 3000
    fc = SimFlightController()
    fc.set_vehicle_state(attitude=Attitude(0.05, -0.02, 1.0))
    try:
        pty_path = fc.serve_pty()
        port = fc.serve_tcp("127.0.0.1", 0)
        print(
            f"  {n} requests per figure in 10 interleaved batches; FC in this process", flush=True
        )
        results: dict[str, Any] = {
            "n": n,
            "pty": _link_figures("pty", f"serial://{pty_path}?baud={UART_BAUD}", n),
            "tcp": _link_figures("tcp", f"tcp://127.0.0.1:{port}", n),
        }
    finally:
        fc.close()
    codec = _codec_rate(n * 3)
    tx = results["tcp"]["bytes_per_cycle_tx"]
    rx = results["tcp"]["bytes_per_cycle_rx"]
    bytes_s = UART_BAUD / BITS_PER_BYTE
    uart = {
        "baud": UART_BAUD,
        "bytes_per_cycle_total": tx + rx,
        "max_cycles_s_stop_and_wait": round(bytes_s / (tx + rx), 1),
        "max_cycles_s_full_duplex": round(bytes_s / max(tx, rx), 1),
    }
    results["uart_115200"] = uart
    rates = (100, 1000) if quick else SERIAL_RATES_HZ
    results["serial_task"] = _serial_task_figures(rates, 0.5 if quick else 2.0)
    results["codec_frames_s"] = round(codec, 1)
    results["target_cycles_s"] = TARGET_CYCLES_S
    results["target_met_tcp"] = results["tcp"]["cycles_s_pipelined"] >= TARGET_CYCLES_S
    print(
        f"  UART {UART_BAUD} baud, {tx + rx:.0f} B per cycle: at most {uart['max_cycles_s_stop_and_wait']:.0f} "
        f"cycles/s stop-and-wait, {uart['max_cycles_s_full_duplex']:.0f}/s full duplex",
        flush=True,
    )
    print(f"  codec alone: {codec:.0f} frames/s encoded + parsed", flush=True)
    verdict = "met" if results["target_met_tcp"] else "NOT met"
    print(f"  target >= {TARGET_CYCLES_S:.0f} cycles/s on TCP loopback: {verdict}", flush=True)
    return results
