"""Firmware facts loadcam relies on, and the SITL's configuration step
(``loadcam/sim/sitl.py`` ``configure_firmware``): no FDM reaches the firmware while it
configures, and a crashed run is reported and run again; the MSP control cycles per second
the firmware allows at two ``serial_update_rate_hz`` (docs/fc-setup.md §2c; printed with
``-s``, never asserted beyond the one-command-per-run ceiling).

The CI tests run a stand-in for the firmware's ``--config`` mode: a real process that binds
its FDM port the way the SITL does (``SO_REUSEADDR``, ``udplink.c``), and, like the SITL
with its IMU device still NULL, dies of SIGSEGV on the second FDM packet that reaches it
(``sitl.c`` ``updateState``); free ports, so a real SITL elsewhere on the host is not
disturbed. The ``sitl`` test does the same against the real firmware on its fixed ports.
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import free_port

from loadcam.config import load_config
from loadcam.msp import Cmd, MspClient, MspError, RcCommand
from loadcam.sim import sitl

STANDIN = """\
import os, signal, socket, sys, time
port = int(os.environ["STANDIN_FDM_PORT"])
count = os.path.join(os.getcwd(), "runs")
runs = int(open(count).read()) + 1 if os.path.exists(count) else 1
open(count, "w").write(str(runs))
if runs <= int(os.environ.get("STANDIN_CRASHES", "0")):
    os.kill(os.getpid(), signal.SIGSEGV)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
try:
    s.bind(("0.0.0.0", port))
    bound = True
except OSError:
    bound = False  # the SITL prints udpInit's -1 and goes on: its socket stays unbound
s.settimeout(0.05)
got, end = 0, time.monotonic() + 0.5
while bound and time.monotonic() < end:  # "configuring"
    try:
        s.recv(2048)
    except TimeoutError:
        continue
    got += 1
    if got >= 2:
        os.kill(os.getpid(), signal.SIGSEGV)  # updateState -> virtualAccSet(NULL)
open("eeprom.bin", "wb").write(bytes(32768))
print("[CONFIG] Config file processed, EEPROM saved")
"""


def _standin(tmp_path: Path) -> Path:
    path = tmp_path / "betaflight_SITL_standin"
    path.write_text(f"#!{sys.executable}\n{STANDIN}")
    path.chmod(0o755)
    return path


@pytest.fixture
def fdm_port(monkeypatch: pytest.MonkeyPatch) -> int:
    port = free_port()
    monkeypatch.setenv("STANDIN_FDM_PORT", str(port))
    return port


class Blaster:
    """Sends FDM-sized packets to a UDP port at ~500 Hz, like a bridge left running."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        packet = struct.pack("<18d", *([1.0] + [0.0] * 17))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not self._stop.wait(0.002):
                s.sendto(packet, ("127.0.0.1", self.port))
                self.sent += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


@pytest.fixture
def blaster(fdm_port: int) -> Iterator[Blaster]:
    b = Blaster(fdm_port)
    yield b
    b.close()


LINES = ["feature RX_MSP", "save"]


def test_fdm_sent_during_the_configuration_never_reaches_the_firmware(
    tmp_path: Path, fdm_port: int, blaster: Blaster
) -> None:
    for run in range(3):
        work = tmp_path / f"w{run}"
        work.mkdir()
        notes = sitl.configure_firmware(_standin(tmp_path), work, LINES, fdm_port=fdm_port)
        assert (work / "eeprom.bin").exists()
        assert len(notes) == 1 and "kept from the firmware" in notes[0], notes
        assert (work / "runs").read_text() == "1"  # not a crash and a retry
    assert blaster.sent > 20
    assert (tmp_path / "w0" / "loadcam-sitl.cli").read_text() == "feature RX_MSP\nsave\n"


def test_a_crashed_configuration_is_run_once_more(
    tmp_path: Path, fdm_port: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STANDIN_CRASHES", "1")
    notes = sitl.configure_firmware(_standin(tmp_path), tmp_path, LINES, fdm_port=fdm_port)
    assert notes == [
        f"config 1: {_standin(tmp_path).name} --config was killed by SIGSEGV; ran it again"
    ]
    assert (tmp_path / "eeprom.bin").exists()


def test_two_crashes_end_in_one_line(
    tmp_path: Path, fdm_port: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STANDIN_CRASHES", "2")
    with pytest.raises(sitl.SitlError) as err:
        sitl.configure_firmware(_standin(tmp_path), tmp_path, LINES, fdm_port=fdm_port)
    text = str(err.value)
    assert "\n" not in text and "was killed by SIGSEGV (run 2 of 2" in text
    assert not (tmp_path / "eeprom.bin").exists()


def test_a_port_held_by_another_firmware_is_named(tmp_path: Path, fdm_port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        other.bind(("0.0.0.0", fdm_port))
        with pytest.raises(sitl.SitlError, match=f"cannot bind UDP {fdm_port}"):
            sitl.configure_firmware(_standin(tmp_path), tmp_path, LINES, fdm_port=fdm_port)


BINARY = os.environ.get(sitl.ENV_VAR, "")
firmware_only = pytest.mark.skipif(
    not (BINARY and os.access(BINARY, os.X_OK)),
    reason=f"{sitl.ENV_VAR} does not name a Betaflight SITL binary (build it yourself)",
)


@pytest.mark.parametrize("rate_hz", [100, 1000])
@pytest.mark.sitl
@firmware_only
def test_msp_cycles_per_second_at_the_serial_rate(tmp_path: Path, rate_hz: int) -> None:
    lines = [ln for ln in sitl.generated_cli(load_config(None)) if ln.strip() != "save"]
    sitl.configure_firmware(
        Path(BINARY), tmp_path, [*lines, f"set serial_update_rate_hz = {rate_hz}", "save"]
    )
    with (tmp_path / "betaflight.log").open("wb") as log:
        proc = subprocess.Popen([BINARY], cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    try:
        url = f"tcp://127.0.0.1:{sitl.MSP_PORT}"
        deadline = time.monotonic() + 2 * sitl.BOOT_TIMEOUT_S
        rc = RcCommand(throttle=1000, aux=(1000,))
        # One client throughout: the SITL serves one TCP client at a time, and its port
        # listens before its TCP thread accepts (a second client right after a first can
        # sit unanswered on a loaded host).
        with MspClient(url, timeout_s=0.5, retries=1, down_after=0) as c:
            while True:
                try:
                    c.api_version()
                    break
                except MspError:
                    assert time.monotonic() < deadline, "the SITL never answered MSP"
                    time.sleep(0.2)
            rates, failed = [], 0
            for pose in (False, True):
                n, t0 = 0, time.monotonic()
                while time.monotonic() - t0 < 3.0:
                    try:
                        c.cycle(rc)
                        if pose:
                            c.read_many((Cmd.RAW_GPS, Cmd.ALTITUDE))
                        n += 1
                    except MspError:
                        failed += 1  # counted and printed: a loaded host, not a fact
                rates.append(n / (time.monotonic() - t0))
            timeouts = c.counters["timeouts"]
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    print(
        f"serial_update_rate_hz {rate_hz}: {rates[0]:.1f} cycles/s, "
        f"{rates[1]:.1f} with the MSP pose read (timeouts {timeouts}, failed cycles {failed})"
    )
    assert 0 < rates[0] <= rate_hz / 2 * 1.1  # one MSP command per serial-task run
    assert 0 < rates[1] <= rate_hz / 3 * 1.1


@pytest.mark.sitl
@firmware_only
def test_the_real_firmware_configures_under_an_fdm_stream(tmp_path: Path) -> None:
    # Without the guard 5 of 10 such runs were killed by SIGSEGV on this firmware.
    lines = sitl.generated_cli(load_config(None))
    b = Blaster(sitl.FDM_PORT)
    try:
        for run in range(4):
            work = tmp_path / f"w{run}"
            work.mkdir()
            notes = sitl.configure_firmware(Path(BINARY), work, lines)
            assert (work / "eeprom.bin").stat().st_size > 0
            assert notes and all("kept from the firmware" in n for n in notes), notes
            print(f"run {run}: {notes}")
    finally:
        b.close()
