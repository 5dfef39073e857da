"""The MSP benchmark runs and counts the bytes a control cycle puts on the wire (no speed
is asserted: speed targets live in ``loadcam bench msp``)."""

from __future__ import annotations

from loadcam.benchmarks import msp


def test_quick_bench_reports_bytes_and_uart_limits() -> None:
    r = msp.run(quick=True)
    for link in ("pty", "tcp"):
        fig = r[link]
        # SET_RAW_RC with 8 channels: 5 header + 16 payload + 1 checksum = 22; ATTITUDE
        # request: 6. Back: empty SET_RAW_RC ack 6; ATTITUDE reply 6 + 6 payload = 12.
        assert fig["bytes_per_cycle_tx"] == 28
        assert fig["bytes_per_cycle_rx"] == 18
        assert fig["timeouts"] == 0 and fig["bad_frames"] == 0
        assert fig["cycles_s_pipelined"] > 0 and fig["pipelined_over_sequential"] > 0
    # 115200 baud / 10 bits = 11520 B/s; 46 B per stop-and-wait cycle -> 250.4 cycles/s.
    assert r["uart_115200"]["max_cycles_s_stop_and_wait"] == 250.4
    assert r["uart_115200"]["max_cycles_s_full_duplex"] == round(11520 / 28, 1)
    # The serial-task model: at most one command per run, so never above the ceiling
    # (2 commands per cycle, 3 with the MSP pose); a rate the link keeps is not asserted.
    serial = r["serial_task"]
    assert set(serial) == {"100", "1000"}
    for rate, fig in serial.items():
        assert fig["ceiling_cycles_s"] == int(rate) / 2
        assert 0 < fig["cycles_s"] <= fig["ceiling_cycles_s"] * 1.1
        assert 0 < fig["cycles_s_with_msp_pose"] <= fig["ceiling_with_msp_pose"] * 1.1
