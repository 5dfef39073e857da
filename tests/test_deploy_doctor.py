"""`loadcam doctor` against the simulated flight controller (real MSP over TCP loopback), a
recording in recorded_frames/, real Zenoh endpoints and keys from `loadcam keys`."""

from __future__ import annotations

import contextlib
import json
import math
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import free_port

from loadcam.cli import main
from loadcam.config import CameraConfig
from loadcam.doctor import _fc_rcmap, check_calibration
from loadcam.keys import generate
from loadcam.sim.fc import SimFlightController
from loadcam.types import Attitude

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT / "recorded_frames" / "swing"
CAMERA = yaml.safe_load((ROOT / "calib" / "sim_camera.yaml").read_text())["camera"]


@pytest.fixture(scope="module")
def keys_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return generate(tmp_path_factory.mktemp("keys"), "quad1").dir


@pytest.fixture
def fc() -> Iterator[tuple[SimFlightController, int]]:
    sim = SimFlightController()
    port = sim.serve_tcp("127.0.0.1", 0)
    yield sim, port
    sim.close()


@contextlib.contextmanager
def _listening() -> Iterator[socket.socket]:
    """A TCP socket listening on a free loopback port, closed when the block ends."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s


def _config(tmp_path: Path, keys_dir: Path | None, **sections: Any) -> Path:
    data: dict[str, Any] = {
        "vehicle": {"id": "quad1"},
        "camera": dict(CAMERA),
        "bus": {"listen": [f"tcp/127.0.0.1:{free_port()}"]},
        "security": {
            "keys_dir": str(keys_dir or ""),
            "ground_listen": f"tls/127.0.0.1:{free_port()}",
        },
    }
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _doctor(
    capsys: pytest.CaptureFixture[str], *args: str
) -> tuple[int, dict[str, list[dict[str, str]]]]:
    code = main(["doctor", "--json", *args])
    out = json.loads(capsys.readouterr().out)
    by_name: dict[str, list[dict[str, str]]] = {}
    for c in out["checks"]:
        by_name.setdefault(c["name"], []).append(c)
    assert out["ok"] == (code == 0)
    return code, by_name


def _levels(checks: dict[str, list[dict[str, str]]], name: str) -> list[str]:
    return [c["level"] for c in checks[name]]


def test_a_healthy_vehicle_passes_every_check(
    tmp_path: Path,
    keys_dir: Path,
    fc: tuple[SimFlightController, int],
    capsys: pytest.CaptureFixture[str],
) -> None:
    sim, port = fc
    cfg = _config(tmp_path, keys_dir)
    code, checks = _doctor(
        capsys,
        "--config",
        str(cfg),
        "--fc",
        f"tcp://127.0.0.1:{port}",
        "--camera",
        f"frames:{RECORDING}",
    )
    assert code == 0
    for name in (
        "config",
        "calibration",
        "camera",
        "fc link",
        "attitude",
        "arming",
        "receiver",
        "bus",
        "security",
    ):
        assert _levels(checks, name) == ["OK"], checks[name]
    assert "BTFL" in checks["fc link"][0]["message"]
    assert "receiver = MSP" in checks["receiver"][0]["message"]
    assert sim.last_rc() is not None and sim.last_rc().throttle == 1000  # the probe stayed disarmed
    assert not sim.armed


def test_text_output_is_one_line_per_check(
    tmp_path: Path, fc: tuple[SimFlightController, int], capsys: pytest.CaptureFixture[str]
) -> None:
    _, port = fc
    cfg = _config(tmp_path, None)
    code = main(["doctor", "--config", str(cfg), "--fc", f"tcp://127.0.0.1:{port}"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 0, "\n".join(lines)  # WARNs only: camera not checked, no gateway
    assert all(line.split()[0] in ("OK", "WARN", "FAIL") for line in lines[:-1])
    assert any(line.startswith("WARN  camera") and "fix: give --source" in line for line in lines)
    assert lines[-1].startswith("doctor: ") and "0 FAIL" in lines[-1]


def test_channel_order_mismatch_names_the_fc_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = SimFlightController(rcmap="TAER")
    port = sim.serve_tcp("127.0.0.1", 0)
    try:
        code, checks = _doctor(
            capsys, "--config", str(_config(tmp_path, None)), "--fc", f"tcp://127.0.0.1:{port}"
        )
    finally:
        sim.close()
    assert code == 1
    (receiver,) = checks["receiver"]
    assert receiver["level"] == "FAIL" and "set control.rcmap: TAER" in receiver["fix"]


@pytest.mark.parametrize(
    ("ours", "fc_map"), [("AETR", "TAER"), ("AETR", "AETR"), ("TAER", "AETR"), ("RTEA", "ETAR")]
)
def test_fc_rcmap_inference(ours: str, fc_map: str) -> None:
    """Simulate the wire: our rcmap places functions on channels, the FC's map reads them."""
    sent = (1511, 1489, 1522, 1000)  # internal order roll, pitch, yaw, throttle = A E R T
    value_of = dict(zip("AERT", sent))
    wire = [value_of[f] for f in ours]
    seen_by_function = {fc_map[i]: wire[i] for i in range(4)}
    seen = tuple(seen_by_function[f] for f in "AERT")
    assert _fc_rcmap(ours, sent, seen) == fc_map


def test_a_tilted_vehicle_warns_and_cannot_arm(
    tmp_path: Path, fc: tuple[SimFlightController, int], capsys: pytest.CaptureFixture[str]
) -> None:
    sim, port = fc
    sim.set_vehicle_state(attitude=Attitude(roll=math.radians(40.0)))
    code, checks = _doctor(
        capsys, "--config", str(_config(tmp_path, None)), "--fc", f"tcp://127.0.0.1:{port}"
    )
    assert code == 1
    assert _levels(checks, "attitude") == ["WARN"] and "+40.0°" in checks["attitude"][0]["message"]
    (arming,) = checks["arming"]
    assert arming["level"] == "FAIL" and "ANGLE" in arming["message"] and "level" in arming["fix"]


def test_a_silent_fc_fails_with_the_likely_causes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    accepted: list[socket.socket] = []
    with _listening() as server:
        t = threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True)
        t.start()
        try:
            code, checks = _doctor(
                capsys,
                "--config",
                str(_config(tmp_path, None)),
                "--fc",
                f"tcp://127.0.0.1:{server.getsockname()[1]}",
                "--timeout",
                "0.3",
            )
        finally:
            for s in accepted:
                s.close()
    assert code == 1
    (link,) = checks["fc link"]
    assert (
        link["level"] == "FAIL"
        and "does not answer MSP" in link["message"]
        and "baud" in link["fix"]
    )


def test_no_fc_and_a_bad_camera_fail(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, checks = _doctor(
        capsys,
        "--config", str(_config(tmp_path, None)),
        "--fc", f"tcp://127.0.0.1:{free_port()}",
        "--camera", f"frames:{tmp_path / 'missing'}",
        "--timeout", "0.3",
    )  # fmt: skip
    assert code == 1
    assert (
        _levels(checks, "fc link") == ["FAIL"] and "cannot open" in checks["fc link"][0]["message"]
    )
    assert _levels(checks, "camera") == ["FAIL"]


def test_camera_size_mismatch_fails(
    tmp_path: Path, fc: tuple[SimFlightController, int], capsys: pytest.CaptureFixture[str]
) -> None:
    _, port = fc
    half = {
        "image_size": [320, 240],
        "camera_matrix": [[260.0, 0.0, 160.0], [0.0, 260.0, 120.0], [0.0, 0.0, 1.0]],
    }
    cfg = _config(tmp_path, None, camera=half)
    code, checks = _doctor(
        capsys,
        "--config",
        str(cfg),
        "--fc",
        f"tcp://127.0.0.1:{port}",
        "--camera",
        f"frames:{RECORDING}",
    )
    assert code == 1
    (cam,) = checks["camera"]
    assert cam["level"] == "FAIL" and "640x480" in cam["message"] and "[640, 480]" in cam["fix"]
    assert _levels(checks, "calibration") == ["OK"]


@pytest.mark.parametrize(
    ("camera", "level", "words"),
    [
        ({}, "WARN", "not calibrated"),
        (
            {"image_size": [320, 240], "camera_matrix": CAMERA["camera_matrix"]},
            "FAIL",
            "outside the 320x240",
        ),
        (
            {"camera_matrix": [[5000.0, 0, 319.5], [0, 5000.0, 239.5], [0, 0, 1]]},
            "WARN",
            "implausible",
        ),
        (
            {"camera_matrix": [[520.0, 0, 500.0], [0, 520.0, 239.5], [0, 0, 1]]},
            "WARN",
            "far from the centre",
        ),
        ({"model": "fov_linear"}, "WARN", "fov_linear"),
        (CAMERA, "OK", "pinhole 640x480"),
    ],
)
def test_calibration_checks(camera: dict[str, Any], level: str, words: str) -> None:
    (c, *_) = check_calibration(CameraConfig(**camera))
    assert c.level == level and words in c.message, c


def test_bad_config_fails_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("control: {rate_hz: 0}\n")
    code, checks = _doctor(capsys, "--config", str(bad))
    assert code == 2  # bad input, as for every sub-command
    assert (
        list(checks) == ["config"]
        and "control.rate_hz must be in" in checks["config"][0]["message"]
    )


def test_endpoint_in_use_and_missing_keys(
    tmp_path: Path, fc: tuple[SimFlightController, int], capsys: pytest.CaptureFixture[str]
) -> None:
    _, port = fc
    with _listening() as holder:
        cfg = _config(
            tmp_path,
            tmp_path / "no-keys",
            bus={"listen": [f"tcp/127.0.0.1:{holder.getsockname()[1]}"]},
        )
        code, checks = _doctor(capsys, "--config", str(cfg), "--fc", f"tcp://127.0.0.1:{port}")
    assert code == 1
    assert _levels(checks, "bus") == ["WARN"] and "in use" in checks["bus"][0]["message"]
    assert (
        _levels(checks, "security") == ["FAIL"]
        and "does not exist" in checks["security"][0]["message"]
    )


def test_connect_endpoints_are_probed(
    tmp_path: Path, fc: tuple[SimFlightController, int], capsys: pytest.CaptureFixture[str]
) -> None:
    _, port = fc
    down = free_port()
    with _listening() as up:
        eps = [f"tls/127.0.0.1:{up.getsockname()[1]}", f"tcp/127.0.0.1:{down}"]
        cfg = _config(tmp_path, None, bus={"mode": "client", "listen": [], "connect": eps})
        code, checks = _doctor(capsys, "--config", str(cfg), "--fc", f"tcp://127.0.0.1:{port}")
    assert code == 0  # a peer that is not up yet is a WARN: start order never matters
    levels = {c["message"].split()[0]: c["level"] for c in checks["bus"]}
    assert levels == {eps[0]: "OK", eps[1]: "WARN"}
