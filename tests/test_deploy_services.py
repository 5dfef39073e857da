"""The on-board programs as systemd runs them: a NOTIFY_SOCKET (a real AF_UNIX datagram
socket here, standing in for systemd) and WATCHDOG_USEC in the environment; each must send
READY=1, then WATCHDOG=1 keep-alives, then STOPPING=1 on SIGTERM."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from conftest import free_port

from loadcam.keys import generate

ROOT = Path(__file__).resolve().parents[1]
WATCHDOG_USEC = 1_000_000  # keep-alives every 0.5 s


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify.sock")
    sock.bind(path)
    sock.settimeout(0.2)
    yield sock, path
    sock.close()


def _run_as_service(
    argv: list[str], notify: tuple[socket.socket, str], run_s: float, log: Path
) -> tuple[list[list[str]], int]:
    """Start ``argv`` with systemd's environment, collect its notifications for ``run_s``
    after READY=1, then SIGTERM it; returns the datagrams (split in lines) and its exit code."""
    sock, path = notify
    env = {
        **os.environ,
        "NOTIFY_SOCKET": path,
        "WATCHDOG_USEC": str(WATCHDOG_USEC),
        "PYTHONUNBUFFERED": "1",
    }
    env.pop("WATCHDOG_PID", None)
    with log.open("wb") as out:
        proc = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
    messages: list[list[str]] = []
    ready_at: float | None = None
    deadline = time.monotonic() + 40
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if ready_at is not None and time.monotonic() - ready_at > run_s:
                break
            try:
                msg = sock.recv(4096).decode().split("\n")
            except TimeoutError:
                continue
            messages.append(msg)
            if "READY=1" in msg and ready_at is None:
                ready_at = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=15)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            try:
                messages.append(sock.recv(4096).decode().split("\n"))
            except TimeoutError:
                break
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return messages, code


def _check_protocol(messages: list[list[str]], run_s: float, log: Path) -> None:
    flat = [line for m in messages for line in m]
    assert "READY=1" in flat, f"no READY=1 (log: {log.read_text()[-500:]})"
    ready = next(i for i, m in enumerate(messages) if "READY=1" in m)
    alive = [i for i, m in enumerate(messages) if m == ["WATCHDOG=1"]]
    assert len([i for i in alive if i > ready]) >= int(run_s / (WATCHDOG_USEC / 2e6)) - 1, messages
    assert "STOPPING=1" in messages[-1] or any("STOPPING=1" in m for m in messages[-3:]), messages


def test_gateway_speaks_sd_notify(notify: tuple[socket.socket, str], tmp_path: Path) -> None:
    keys = generate(tmp_path / "keys", "quad1")
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "vehicle": {"id": "quad1"},
                "bus": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
                "security": {
                    "keys_dir": str(keys.dir),
                    "ground_listen": f"tls/127.0.0.1:{free_port()}",
                },
            }
        )
    )
    log = tmp_path / "gateway.log"
    messages, code = _run_as_service(
        [sys.executable, "-m", "loadcam.gateway", "--config", str(cfg)], notify, 2.0, log
    )
    assert code == 0, log.read_text()
    _check_protocol(messages, 2.0, log)
    assert any(line.startswith("STATUS=") for m in messages for line in m)


def test_gateway_refuses_a_config_without_keys(tmp_path: Path) -> None:
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("security: {keys_dir: ''}\n")
    r = subprocess.run(
        [sys.executable, "-m", "loadcam.gateway", "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "security.keys_dir is empty" in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "module", "extra"),
    [
        ("control", "loadcam.control", ["--fc", "sim", "--no-blackbox"]),
        ("track", "loadcam.track", ["--source", "sim"]),
    ],
)
def test_track_and_control_speak_sd_notify(
    notify: tuple[socket.socket, str], tmp_path: Path, name: str, module: str, extra: list[str]
) -> None:
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(yaml.safe_dump({"bus": {"listen": [f"tcp/127.0.0.1:{free_port()}"]}}))
    log = tmp_path / f"{name}.log"
    messages, code = _run_as_service(
        [sys.executable, "-m", "loadcam", name, "--config", str(cfg), *extra], notify, 2.0, log
    )
    assert code == 0, log.read_text()[-500:]
    _check_protocol(messages, 2.0, log)
