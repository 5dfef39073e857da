"""MspClient against the simulated FC over a real pty and real TCP loopback: typed calls,
the pipelined cycle, silent peers, misbehaving peers, link loss and reconnect."""

from __future__ import annotations

import contextlib
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import free_port
from hypothesis import given, settings
from hypothesis import strategies as st

from loadcam.msp import (
    Direction,
    MspAttitude,
    MspClient,
    MspError,
    MspErrorReply,
    MspFrame,
    MspLinkDown,
    MspParser,
    MspTimeout,
    MspUrlError,
    RcCommand,
    client_from_config,
    encode_frame,
    open_pty_pair,
    parse_url,
)
from loadcam.msp.client import MspClient as _Client
from loadcam.sim.fc import SimFlightController
from loadcam.types import Attitude

# Generous: the machine is shared, and only the timeout tests need a reply to be missing.
TIMEOUT = 1.0


@pytest.fixture
def fc() -> Iterator[SimFlightController]:
    # RX-loss timing is tested on a manual clock (test_sim_fc); here a loaded machine
    # must not turn a pause between two requests into an RX loss.
    sim = SimFlightController(rcmap="AETR", rx_loss_s=2.0, failsafe_delay_s=5.0)
    sim.set_vehicle_state(
        attitude=Attitude(math.radians(3.0), math.radians(-4.0), math.radians(200.0)),
        altitude_m=12.34,
        vario_m_s=-0.5,
    )
    yield sim
    sim.close()


@pytest.fixture(params=["pty", "tcp"])
def url(request: pytest.FixtureRequest, fc: SimFlightController) -> str:
    if request.param == "pty":
        return f"serial://{fc.serve_pty()}?baud=115200"
    return f"tcp://127.0.0.1:{fc.serve_tcp('127.0.0.1', free_port())}"


def _eventually(fn: Callable[[], object], tries: int = 100, pause_s: float = 0.02) -> object:
    """Call ``fn`` until it stops raising MspError (for reconnect backoff)."""
    last: Exception | None = None
    for _ in range(tries):
        try:
            return fn()
        except MspError as exc:
            last = exc
            time.sleep(pause_s)
    raise AssertionError(f"never succeeded: {last}")


def test_typed_calls(url: str) -> None:
    with MspClient(url, timeout_s=TIMEOUT, retries=1) as c:
        assert c.link_state == "up"
        assert str(c.api_version()) == "1.46"
        assert c.fc_variant().identifier == "BTFL"
        assert str(c.fc_version()) == "4.5.1"
        status = c.status()
        assert status.arming_disable_names == ["RXLOSS"]  # no RC frame yet
        assert c.attitude() == MspAttitude(30, 40, 200)  # pitch -4° nose up -> MSP +40
        att = c.attitude_loadcam()
        assert att.roll == pytest.approx(math.radians(3.0))
        assert att.pitch == pytest.approx(math.radians(-4.0))
        assert att.yaw == pytest.approx(math.radians(200.0 - 360.0))
        alt = c.altitude()
        assert alt.altitude_m == pytest.approx(12.34) and alt.vario_m_s == pytest.approx(-0.5)
        assert c.raw_gps().num_sat == 12
        assert c.analog().voltage_v == pytest.approx(16.4)
        assert c.motor().outputs[:4] == (1000, 1000, 1000, 1000)
        assert c.raw_imu().acc[2] > 400
        c.set_raw_rc(RcCommand(1400, 1450, 1550, 1000, (1000, 1200)))
        rc = c.rc()
        assert rc.channels_us[:6] == (1400, 1450, 1550, 1000, 1000, 1200)
        assert rc.channels_us[6:] == (0,) * 12  # channels not sent read back as 0
        counters = c.counters
        assert counters["frames_tx"] == counters["frames_rx"] == 13
        assert counters["timeouts"] == counters["bad_checksum"] == counters["unexpected"] == 0


def test_pipelined_cycle_drives_the_fc(url: str, fc: SimFlightController) -> None:
    with MspClient(url, timeout_s=TIMEOUT, retries=1) as c:
        for _ in range(20):
            msg = c.cycle(RcCommand(1500, 1500, 1500, 1000, (1800,)))
            assert msg == MspAttitude(30, 40, 200)
        assert fc.last_rc() == RcCommand(1500, 1500, 1500, 1000, (1800,))
        assert fc.state().armed  # AUX1 high, throttle low, level enough (5°)
        assert c.counters["frames_tx"] == 40 and c.counters["frames_rx"] == 40


def test_msp_v2_requests(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=TIMEOUT, version=2) as c:
        assert c.attitude() == MspAttitude(30, 40, 200)
        assert c.cycle(RcCommand()) == MspAttitude(30, 40, 200)


def test_error_reply_names_the_command(url: str) -> None:
    with MspClient(url, timeout_s=TIMEOUT) as c:
        with pytest.raises(MspErrorReply, match=r"command 77 \(77\)"):
            c.request(77)
        with pytest.raises(MspErrorReply, match="MSP_SET_RAW_RC"):
            c.request(200, bytes(2 * 19))  # 19 channels: Betaflight refuses more than 18
        assert c.counters["error_replies"] == 2
        assert c.attitude() == MspAttitude(30, 40, 200)  # the link is still in step


def test_concurrent_callers_each_get_their_own_reply(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    errors: list[str] = []
    with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=0.5, retries=2) as c:

        def work(kind: str) -> None:
            for _ in range(50):
                if kind == "att" and c.attitude() != MspAttitude(30, 40, 200):
                    errors.append("attitude mismatch")
                if kind == "alt" and c.altitude().altitude_cm != 1234:
                    errors.append("altitude mismatch")

        threads = [threading.Thread(target=work, args=(k,)) for k in ("att", "alt", "att", "alt")]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []
        assert c.counters["unexpected"] == 0


# --------------------------------------------------------------------------- silent peers


def test_silent_tcp_peer_times_out_then_fails_fast() -> None:
    listener = socket.create_server(("127.0.0.1", free_port()))
    port = listener.getsockname()[1]
    try:
        c = MspClient(
            f"tcp://127.0.0.1:{port}", timeout_s=0.05, retries=2, down_after=2, reconnect_min_s=5.0
        )
        with pytest.raises(MspTimeout, match=r"no reply .* MSP_ATTITUDE after 3 tries of 0.05 s"):
            c.attitude()
        assert c.counters["timeouts"] == 3
        assert c.link_state == "up"
        with pytest.raises(MspTimeout):
            c.attitude()
        assert c.link_state == "down"  # two silent requests in a row
        with pytest.raises(MspLinkDown, match="silent for 2 requests"):
            c.attitude()  # fails fast: reconnect not due for 5 s
        assert c.counters["timeouts"] == 6
        c.close()
    finally:
        listener.close()


def test_silent_pty_times_out() -> None:
    master, slave, path = open_pty_pair()
    try:
        with MspClient(f"serial://{path}", timeout_s=0.05, retries=1) as c:
            with pytest.raises(MspTimeout):
                c.api_version()
            assert c.counters["timeouts"] == 2
            # The request really went out on the wire.
            assert MspParser().feed(os.read(master, 100))[0].command == 1
    finally:
        os.close(master)
        os.close(slave)


def test_missing_port_is_down_with_the_reason() -> None:
    c = MspClient("serial:///dev/loadcam-no-such-port", timeout_s=0.05, reconnect_min_s=0.01)
    assert c.link_state == "down"
    with pytest.raises(MspLinkDown, match="No such file"):
        _eventually_fail(c)
    c.close()


def _eventually_fail(c: _Client) -> None:
    time.sleep(0.02)
    c.attitude()


@pytest.mark.parametrize(
    "bad",
    [
        "",
        "ttyUSB0",
        "serial://dev/ttyUSB0",
        "serial:///dev/ttyUSB0?baud=12",
        "serial:///dev/x?speed=9600",
        "tcp://127.0.0.1",
        "tcp://:5761",
        "tcp://host:99999",
        "udp://127.0.0.1:5761",
        "simulator",
    ],
)
def test_bad_url_lists_the_forms(bad: str) -> None:
    with pytest.raises(MspUrlError) as info:
        MspClient(bad)
    assert "\n" not in str(info.value)
    if bad.startswith(("udp", "sim", "ttyUSB0")) or bad == "":
        assert "serial:///dev/ttyUSB0?baud=115200, tcp://HOST:PORT, sim" in str(info.value)


def test_good_urls_parse() -> None:
    assert parse_url("serial:///dev/ttyACM0?baud=921600").baud == 921600
    assert parse_url("serial:///dev/ttyACM0").baud == 115200
    assert parse_url("tcp://[::1]:5761").host == "::1"
    assert parse_url("sim").kind == "sim"


def test_the_sim_scheme_is_registered_by_the_simulator_not_known_to_msp() -> None:
    """msp.transport imports no simulator: ``sim`` parses once loadcam.sim.fc registered it
    (the entry point imports it), and a new scheme needs only register_scheme."""
    code = (
        "from loadcam.msp import transport as t\n"
        "try:\n    t.parse_url('sim')\nexcept t.MspUrlError as e:\n    print('refused:', e)\n"
        "import loadcam.sim.fc\n"
        "print(t.open_transport('sim').name)\n"
        "t.register_scheme(t.Scheme('loop', 'loop', lambda u: t.LinkUrl('loop', path=u),"
        " lambda link, _s: loadcam.sim.fc.SimTransport()))\n"
        "print(t.parse_url('loop://x'), t.open_transport('loop://x').name)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout.splitlines()
    assert out[0].startswith("refused: unknown flight-controller URL 'sim'; use one of: serial")
    assert out[1:] == ["sim", "loop://x sim"]


# --------------------------------------------------------------------------- misbehaving peer


class _NoisyPeer:
    """A TCP peer that answers through the simulated FC but first sends garbage, a frame
    with a bad checksum and a reply to a different command."""

    def __init__(self, fc: SimFlightController) -> None:
        self.fc = fc
        self.listener = socket.create_server(("127.0.0.1", free_port()))
        self.port = self.listener.getsockname()[1]
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            conn, _ = self.listener.accept()
        except OSError:
            return
        parser = MspParser()
        with conn:
            while True:
                try:
                    data = conn.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                for frame in parser.feed(data):
                    reply = self.fc.handle_frame(frame)
                    assert reply is not None
                    good = bytearray(encode_frame(reply))
                    bad = bytearray(good)
                    bad[-1] ^= 0x5A
                    other = encode_frame(MspFrame(1, Direction.REPLY, 109, bytes(6)))
                    conn.sendall(b"\x00garbage$$" + bytes(bad) + other + bytes(good))

    def close(self) -> None:
        self.listener.close()


def test_garbage_bad_checksums_and_other_replies_are_counted_and_skipped(
    fc: SimFlightController,
) -> None:
    peer = _NoisyPeer(fc)
    try:
        with MspClient(f"tcp://127.0.0.1:{peer.port}", timeout_s=TIMEOUT) as c:
            for _ in range(5):
                assert c.attitude() == MspAttitude(30, 40, 200)
            counters = c.counters
            assert counters["bad_checksum"] == 5
            assert counters["unexpected"] == 5
            assert counters["garbage_bytes"] >= 5 * 8
            assert counters["timeouts"] == 0
    finally:
        peer.close()


# --------------------------------------------------------------------------- link loss


def test_tcp_reset_then_reconnect(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=TIMEOUT, reconnect_min_s=0.02) as c:
        assert c.attitude() == MspAttitude(30, 40, 200)
        fc.drop_clients()
        with pytest.raises(MspLinkDown):
            for _ in range(20):  # the reset is seen by the next read or write
                c.attitude()
        assert c.link_state == "down"
        assert _eventually(c.attitude) == MspAttitude(30, 40, 200)
        assert c.link_state == "up"
        assert c.counters["reconnects"] == 1
        assert c.counters["link_losses"] == 1
    assert fc.counters["connections"] == 2


def test_pty_closed_then_back_on_the_same_path(fc: SimFlightController, tmp_path: Path) -> None:
    link = str(tmp_path / "ttyFC")
    fc.serve_pty(link)
    with MspClient(f"serial://{link}", timeout_s=TIMEOUT, reconnect_min_s=0.02) as c:
        assert c.attitude() == MspAttitude(30, 40, 200)
        fc.close_pty()  # as if the USB cable were pulled
        with pytest.raises(MspLinkDown):
            for _ in range(20):
                c.attitude()
        with pytest.raises(MspLinkDown):
            c.attitude()  # the port is gone: reconnecting fails, fast
        fc.serve_pty(link)  # plugged back in
        assert _eventually(c.attitude) == MspAttitude(30, 40, 200)
        assert c.counters["reconnects"] == 1


def test_cycle_fails_fast_while_down_and_never_leaks_other_errors(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    c = MspClient(f"tcp://127.0.0.1:{port}", timeout_s=TIMEOUT, reconnect_min_s=5.0)
    fc.close()
    raised = []
    for _ in range(5):
        try:
            c.cycle(RcCommand())
        except MspError as exc:  # anything else would fail the test
            raised.append(type(exc).__name__)
    assert set(raised) <= {"MspLinkDown", "MspTimeout"} and "MspLinkDown" in raised
    c.close()


# --------------------------------------------------------------------------- hostile bytes


class _ScriptedPeer:
    """An in-memory byte peer: answers each write with the next scripted chunk."""

    def __init__(self, chunks: list[bytes]) -> None:
        self.name = "scripted"
        self.chunks = list(chunks)
        self.rx = bytearray()

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def write(self, data: bytes) -> None:
        if self.chunks:
            self.rx += self.chunks.pop(0)

    def read(self, timeout_s: float) -> bytes:
        data, self.rx = bytes(self.rx), bytearray()
        return data


_replies = st.builds(
    lambda d, cmd, p: encode_frame(MspFrame(1, d, cmd, p)),
    st.sampled_from([Direction.REPLY, Direction.ERROR]),
    st.sampled_from([101, 105, 106, 108, 109, 200]),
    st.binary(max_size=40),
)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.one_of(st.binary(max_size=64), _replies), max_size=6),
    st.sampled_from(["attitude", "status", "rc", "cycle", "raw_gps", "altitude"]),
)
def test_hostile_replies_only_ever_raise_the_msp_family(chunks: list[bytes], call: str) -> None:
    # Random bytes and well-framed replies with random (often short) payloads: the client
    # returns a message or raises MspError; anything else escaping fails the test.
    c = MspClient(_ScriptedPeer(chunks), timeout_s=0.001, retries=2, down_after=0)
    fn = (lambda: c.cycle(RcCommand())) if call == "cycle" else getattr(c, call)
    with contextlib.suppress(MspError):
        fn()


@pytest.mark.parametrize(
    "payload,match",
    [
        (b"\x01\x02", "MSP_ATTITUDE needs at least 6 bytes, got 2"),
        (b"", "MSP_ATTITUDE needs at least 6"),
    ],
)
def test_short_reply_is_a_decode_error(payload: bytes, match: str) -> None:
    reply = encode_frame(MspFrame(1, Direction.REPLY, 108, payload))
    c = MspClient(_ScriptedPeer([reply]), timeout_s=0.01, retries=0)
    with pytest.raises(MspError, match=match):
        c.attitude()
    assert c.counters["decode_errors"] == 1


def test_client_from_config(fc: SimFlightController) -> None:
    from loadcam.config import Config, ConfigError, from_dict

    port = fc.serve_tcp("127.0.0.1", free_port())
    cfg = from_dict(
        Config,
        {
            "fc": {
                "url": f"tcp://127.0.0.1:{port}",
                "timeout_s": 0.3,
                "retries": 1,
                "msp_version": 2,
            },
            "control": {"rcmap": "TAER"},
        },
    )
    with client_from_config(cfg) as c:
        assert (c.timeout_s, c.retries, c.version, c.rcmap) == (0.3, 1, 2, "TAER")
        assert c.attitude() == MspAttitude(30, 40, 200)
    with pytest.raises(ConfigError, match=r"fc\.msp_version must be one of 1, 2"):
        from_dict(Config, {"fc": {"msp_version": 3}})


@pytest.mark.parametrize(
    "command,payload", [(70000, b""), (-1, b""), (108, bytes(70000)), ("108", b"")]
)
def test_impossible_requests_are_msp_value_errors(command: object, payload: bytes) -> None:
    c = MspClient("sim", timeout_s=0.1)
    with pytest.raises(MspError):
        c.request(command, payload)  # type: ignore[arg-type]
    assert c.counters["frames_tx"] == 0
