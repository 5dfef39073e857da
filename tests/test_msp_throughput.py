"""One MSP command per serial-task run (the simulated FC), MSP_MULTIPLE_MSP, and the loop
pacer. Timing rules run on a hand-stepped FC clock (no wall-clock assertions); the
MULTIPLE_MSP tests use real bytes over TCP loopback."""

from __future__ import annotations

import pytest
from conftest import free_port

from loadcam.msp import MspClient, MspErrorReply
from loadcam.msp.codec import MspParser, request_bytes
from loadcam.msp.messages import (
    Cmd,
    MspAttitude,
    MspDecodeError,
    RcCommand,
    SetRawRc,
    Status,
    multiple_msp_replies,
    multiple_msp_request,
)
from loadcam.msp.pacing import LinkPacer
from loadcam.sim.fc import FcClock, SimFlightController, SimTransport


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _replies(data: bytes) -> list[int]:
    return [f.command for f in MspParser().feed(data)]


def test_one_command_per_serial_task_run() -> None:
    clock = Clock()
    fc = SimFlightController(clock=clock, msp_rate_hz=100.0)
    s = fc.session()
    burst = b"".join(request_bytes(c, b"") for c in (Cmd.ATTITUDE, Cmd.STATUS, Cmd.ALTITUDE))
    first = _replies(s.feed(burst))  # t = 100.000 is a tick: the first one at once
    assert first == [Cmd.ATTITUDE]
    assert s.next_due_s() == pytest.approx(0.01)
    clock.t += 0.005
    assert _replies(s.poll()) == []  # between runs: nothing
    clock.t += 0.005
    assert _replies(s.poll()) == [Cmd.STATUS]
    clock.t += 0.010
    assert _replies(s.poll()) == [Cmd.ALTITUDE]
    assert s.next_due_s() is None
    assert fc.counters["msp_deferred"] == 2


def test_queued_rc_is_late_rc() -> None:
    clock = Clock()
    clock.t = 100.0005  # just after a run: the next is at 100.010
    fc = SimFlightController(clock=clock, msp_rate_hz=100.0)
    s = fc.session()
    rc = SetRawRc.from_rc(RcCommand(throttle=1000, aux=(2000,))).encode()
    assert _replies(s.feed(request_bytes(Cmd.SET_RAW_RC, rc))) == []
    assert fc.last_rc() is None  # not handled yet
    clock.t = 100.010
    assert _replies(s.poll()) == [Cmd.SET_RAW_RC]
    last = fc.last_rc()
    assert last is not None and last.aux == (2000,)


def test_unlimited_answers_everything_at_once() -> None:
    fc = SimFlightController(clock=Clock())
    burst = b"".join(request_bytes(c, b"") for c in (Cmd.ATTITUDE, Cmd.STATUS, Cmd.ALTITUDE))
    assert _replies(fc.session().feed(burst)) == [Cmd.ATTITUDE, Cmd.STATUS, Cmd.ALTITUDE]


def test_an_in_process_client_waits_on_the_fc_clock() -> None:
    """sim --fast's link: the simulated clock stands still, the client's waits for queued
    replies advance the FC's own clock (FcClock), one serial-task period per request."""
    sim_s = [100.0005]
    clock = FcClock(lambda: sim_s[0])
    fc = SimFlightController(clock=clock, msp_rate_hz=100.0)
    client = MspClient(SimTransport(fc, sleep=clock.sleep), timeout_s=0.5, retries=0)
    client.set_raw_rc(RcCommand(throttle=1000, aux=(2000,)))
    client.status()
    client.attitude()
    # one run per request (the client's first contact asks MSP_API_VERSION too): at .010,
    # .020, .030 and .040; no host time went into waiting
    assert fc.counters["frames_rx"] == 4
    assert clock() == pytest.approx(100.040)
    assert fc.state().t_s == pytest.approx(100.040)
    last = fc.last_rc()
    assert last is not None and last.aux == (2000,)
    sim_s[0] = 100.020  # the simulated clock is behind the FC's: the FC never goes back
    assert clock() == pytest.approx(100.040)
    sim_s[0] = 100.5
    assert clock() == 100.5


def test_rate_is_validated() -> None:
    with pytest.raises(ValueError, match="msp_rate_hz"):
        SimFlightController(msp_rate_hz=0.5)


def test_multiple_msp_layout() -> None:
    assert multiple_msp_request([108, 101]) == bytes((108, 101))
    payload = bytes((2, 1, 2, 0, 1, 9))
    assert multiple_msp_replies([1, 2, 3], payload) == {1: b"\x01\x02", 2: b"", 3: b"\x09"}
    assert multiple_msp_replies([1, 2, 3], bytes((1, 7))) == {1: b"\x07"}  # FC buffer full
    with pytest.raises(MspDecodeError, match="says 5 bytes"):
        multiple_msp_replies([1], bytes((5, 1)))


@pytest.fixture
def tcp_fc() -> tuple[SimFlightController, int]:
    fc = SimFlightController(msp_rate_hz=200.0)
    port = fc.serve_tcp("127.0.0.1", free_port())
    yield fc, port
    fc.close()


def test_read_many_uses_one_command(tcp_fc: tuple[SimFlightController, int]) -> None:
    fc, port = tcp_fc
    with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=1.0) as c:
        before = fc.counters["frames_rx"]
        got = c.read_many((Cmd.ATTITUDE, Cmd.STATUS, Cmd.ALTITUDE))
        assert fc.counters["frames_rx"] - before == 1  # one serial-task run
        assert c.has_multiple_msp is True
        MspAttitude.decode(got[Cmd.ATTITUDE])
        assert Status.decode(got[Cmd.STATUS]).arming_disable_count == 26
        with pytest.raises(MspErrorReply):
            c.read_many((Cmd.ATTITUDE, 77))  # one refused read refuses the bundle


class NoMultipleFc(SimFlightController):
    """Firmware without MSP_MULTIPLE_MSP (iNAV): it refuses 230."""

    def _answer(self, command: int, payload: bytes) -> bytes | None:
        return None if command == Cmd.MULTIPLE_MSP else super()._answer(command, payload)


def test_read_many_falls_back_to_pipelined_requests() -> None:
    fc = NoMultipleFc()
    port = fc.serve_tcp("127.0.0.1", free_port())
    try:
        with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=1.0) as c:
            got = c.read_many((Cmd.ATTITUDE, Cmd.ALTITUDE))
            assert set(got) == {Cmd.ATTITUDE, Cmd.ALTITUDE}
            assert c.has_multiple_msp is False
            before = fc.counters["frames_rx"]
            c.read_many((Cmd.ATTITUDE, Cmd.ALTITUDE))
            assert fc.counters["frames_rx"] - before == 2  # not asked for 230 again
    finally:
        fc.close()


def test_pacer_follows_the_link() -> None:
    p = LinkPacer(100.0)
    t = 0.0
    changed = []
    for _ in range(60):  # a link that takes 21 ms a cycle (47/s, as the SITL measured)
        t += 0.021
        changed.append(p.update(0.021, t))
    assert sum(changed) == 1 and p.limited
    assert p.rate_hz == pytest.approx(0.9 / 0.021, rel=0.01)
    assert "paced to 43 Hz of 100" in p.text()
    for _ in range(200):  # the link gets fast again: back to the configured rate
        t += 0.01
        p.update(0.002, t)
    assert not p.limited and p.rate_hz == 100.0 and p.text() == "100 Hz"


def test_pacer_ignores_small_changes_and_bad_samples() -> None:
    p = LinkPacer(50.0)
    t = 0.0
    for _ in range(300):
        t += 0.02
        assert not p.update(0.0185, t)  # 54 cycles/s * 0.9 = 48.6: within 10 % of 50
        assert not p.update(float("nan"), t)
    assert p.rate_hz == 50.0
