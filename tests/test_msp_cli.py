"""``loadcam fc-info`` as a subprocess against a simulated FC on TCP loopback and a pty."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest
from conftest import free_port

from loadcam.msp import MspClient, RcCommand, open_pty_pair
from loadcam.sim.fc import SimFlightController
from loadcam.types import Attitude


def _fc_info(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", "fc-info", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.fixture
def fc() -> Iterator[SimFlightController]:
    sim = SimFlightController(rcmap="AETR", rx_loss_s=2.0, failsafe_delay_s=5.0)  # loaded machine
    sim.set_vehicle_state(
        attitude=Attitude(math.radians(-5.0), math.radians(7.5), math.radians(90.0)),
        altitude_m=3.21,
        vario_m_s=0.4,
    )
    yield sim
    sim.close()


def test_json_against_a_tcp_fc(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    stop = threading.Event()

    def pilot() -> None:  # RC must keep coming, or the FC declares RX loss after 150 ms
        with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=0.5) as c:
            while not stop.is_set():
                c.set_raw_rc(RcCommand(1500, 1500, 1500, 1300, (1000,)))  # throttle up
                time.sleep(0.02)

    sender = threading.Thread(target=pilot)
    sender.start()
    try:
        out = _fc_info("--fc", f"tcp://127.0.0.1:{port}", "--json", "--timeout", "5")
    finally:
        stop.set()
        sender.join()
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1
    info = json.loads(lines[0])
    assert info["variant"] == "BTFL"
    assert info["api_version"] == "1.46"
    assert info["fc_version"] == "4.5.1"
    assert info["attitude_deg"] == [-5.0, 7.5, 90.0]  # loadcam convention: pitch nose up +
    assert info["altitude_m"] == pytest.approx(3.21)
    assert info["rc_us"][:5] == [1500, 1500, 1500, 1300, 1000]
    assert info["arming_disable_flags"] == ["THROTTLE"]
    assert info["counters"]["frames_rx"] == 7 and info["counters"]["timeouts"] == 0


def test_text_output_over_a_pty(fc: SimFlightController) -> None:
    out = _fc_info("--fc", f"serial://{fc.serve_pty()}", "--timeout", "5")
    assert out.returncode == 0, out.stderr
    assert "firmware           Betaflight 4.5.1 (BTFL, MSP API 1.46)" in out.stdout
    assert "arming disabled by: RXLOSS" in out.stdout
    assert "roll -5.0°  pitch +7.5° (nose up +)  yaw +90.0°" in out.stdout


def test_watch_is_bounded_by_count(fc: SimFlightController) -> None:
    port = fc.serve_tcp("127.0.0.1", free_port())
    out = _fc_info(
        "--fc",
        f"tcp://127.0.0.1:{port}",
        "--watch",
        "--count",
        "3",
        "--rate",
        "50",
        "--json",
        "--timeout",
        "5",
    )
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.strip().splitlines()]
    assert [r["attitude_deg"] for r in rows] == [[-5.0, 7.5, 90.0]] * 3


def test_sim_alone() -> None:
    out = _fc_info("--fc", "sim", "--json", "--timeout", "5")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["attitude_deg"] == [0.0, 0.0, 0.0]


def test_silent_port_exits_2_with_one_line() -> None:
    master, slave, path = open_pty_pair()
    try:
        out = _fc_info("--fc", f"serial://{path}", "--timeout", "0.3")
    finally:
        os.close(master)
        os.close(slave)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1
    assert "no reply from" in out.stderr and "within 0.3 s" in out.stderr


@pytest.mark.parametrize(
    "args,match",
    [
        (["--fc", "bogus"], "use one of: serial:///dev/ttyUSB0?baud=115200, tcp://HOST:PORT, sim"),
        (["--fc", "serial:///dev/loadcam-none"], "cannot open /dev/loadcam-none"),
        (["--fc", "sim", "--timeout", "0"], "--timeout must be a positive"),
        (["--fc", "sim", "--watch", "--count", "0"], "--count must be >= 1"),
    ],
)
def test_bad_input_exits_2_with_a_reason(args: list[str], match: str) -> None:
    out = _fc_info(*args)
    assert out.returncode == 2
    assert match in out.stderr
    assert out.stderr.count("\n") == 1


def test_connection_refused_exits_2() -> None:
    out = _fc_info("--fc", f"tcp://127.0.0.1:{free_port()}")
    assert out.returncode == 2
    assert "cannot connect to 127.0.0.1" in out.stderr


def test_standalone_simulated_fc_process() -> None:
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "loadcam.sim.fc", "--tcp", str(port), "--seconds", "20"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert server.stdout is not None
        assert server.stdout.readline().strip() == f"simulated FC on tcp://127.0.0.1:{port}"
        out = _fc_info("--fc", f"tcp://127.0.0.1:{port}", "--json", "--timeout", "5")
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout)["variant"] == "BTFL"
    finally:
        server.terminate()
        server.wait(timeout=10)
