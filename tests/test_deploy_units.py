"""The systemd units and example configs in deploy/ and config/ say what INSTALL.md promises."""

from __future__ import annotations

import configparser
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest
import zenoh

from loadcam.cli import SUBCOMMANDS, build_parser
from loadcam.config import load_config

ROOT = Path(__file__).resolve().parents[1]
UNITS = ROOT / "deploy" / "systemd"
SERVICES = ("loadcam-track.service", "loadcam-control.service", "loadcam-gateway.service")


def _unit(name: str) -> configparser.ConfigParser:
    p = configparser.ConfigParser(interpolation=None, strict=False)
    p.optionxform = str  # type: ignore[assignment,method-assign]
    p.read(UNITS / name)
    return p


@pytest.mark.parametrize("name", SERVICES)
def test_service_is_notify_with_watchdog_and_backoff(name: str) -> None:
    s = _unit(name)["Service"]
    assert s["Type"] == "notify" and s["NotifyAccess"] == "main"
    assert s["WatchdogSec"].endswith("s") and float(s["WatchdogSec"][:-1]) >= 2
    assert s["Restart"] == "on-failure"
    assert "RestartSec" in s and "RestartSteps" in s and "RestartMaxDelaySec" in s
    assert _unit(name)["Unit"]["StartLimitIntervalSec"] == "0"
    assert s["User"] == "loadcam" and s["NoNewPrivileges"] == "yes"


def test_controller_does_not_depend_on_the_tracker() -> None:
    control = _unit("loadcam-control.service")["Unit"]
    for dep in ("Requires", "BindsTo", "Requisite", "PartOf", "Wants", "After"):
        assert "loadcam-track" not in control.get(dep, ""), dep
    track = _unit("loadcam-track.service")["Unit"]
    assert (
        "loadcam-control.service" in track["After"] and "loadcam-control.service" in track["Wants"]
    )
    for hard in ("Requires", "BindsTo", "Requisite", "PartOf"):
        assert hard not in track, hard


@pytest.mark.parametrize("name", ["loadcam-track.service", "loadcam-control.service"])
def test_exec_start_is_a_valid_loadcam_command_line(name: str) -> None:
    argv = shlex.split(_unit(name)["Service"]["ExecStart"])
    assert argv[0] == "/opt/loadcam/.venv/bin/loadcam"
    sub = argv[1]
    assert sub in SUBCOMMANDS
    parser = build_parser(sub)
    args = parser.parse_args(argv[1:])
    assert args.config == "/etc/loadcam/vehicle.yaml"


def test_gateway_exec_start_parses() -> None:
    argv = shlex.split(_unit("loadcam-gateway.service")["Service"]["ExecStart"])
    assert argv[1:4] == ["-m", "loadcam.gateway", "--config"]


def test_target_pulls_in_all_services() -> None:
    wants = _unit("loadcam.target")["Unit"]["Wants"].split()
    assert sorted(wants) == sorted(SERVICES)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_systemd_analyze_finds_nothing_but_the_missing_install() -> None:
    """Everything systemd-analyze says is either the not-installed binary or, on systemd < 254,
    the unknown backoff keys."""
    r = subprocess.run(
        [
            "systemd-analyze",
            "verify",
            "--man=no",
            *(str(UNITS / n) for n in (*SERVICES, "loadcam.target")),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    allowed = (
        "is not executable",
        "Unknown key 'RestartSteps'",
        "Unknown key 'RestartMaxDelaySec'",
    )
    other = [
        line
        for line in (r.stdout + r.stderr).splitlines()
        if line.strip() and not any(a in line for a in allowed)
    ]
    assert other == []


@pytest.mark.parametrize("name", ["example.yaml", "ground.yaml"])
def test_example_configs_load(name: str) -> None:
    cfg = load_config(ROOT / "config" / name)
    assert cfg.vehicle.id == "quad1"


def test_drone_example_keeps_the_bus_on_loopback() -> None:
    cfg = load_config(ROOT / "config" / "example.yaml")
    assert all(ep.startswith("tcp/127.0.0.1:") for ep in cfg.bus.listen)
    assert cfg.bus.ground_listen == [] and cfg.security.ground_listen.startswith("tls/")
    ground = load_config(ROOT / "config" / "ground.yaml")
    assert ground.bus.mode == "client" and ground.bus.listen == []


@pytest.mark.parametrize("name", ["zenoh-drone.json5", "zenoh-ground.json5"])
def test_zenoh_examples_parse(name: str) -> None:
    conf = zenoh.Config.from_file(str(ROOT / "deploy" / name))
    assert conf.get_json("transport/link/tls/root_ca_certificate").strip('"').endswith("ca.pem")


def test_drone_example_acl_is_the_one_the_gateway_builds() -> None:
    """deploy/zenoh-drone.json5 is in step with loadcam.bus.security (regenerate with
    deploy/regenerate_examples.py)."""
    import json

    from loadcam.bus.security import access_control

    conf = zenoh.Config.from_file(str(ROOT / "deploy" / "zenoh-drone.json5"))
    assert json.loads(conf.get_json("access_control")) == json.loads(
        zenoh.Config.from_json5(json.dumps({"access_control": access_control("quad1")})).get_json(
            "access_control"
        )
    )
