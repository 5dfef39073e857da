"""Rendered recordings: the pendulum, ``loadcam render`` and the docs/design.md §4 format."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from loadcam.cli import main
from loadcam.config import load_config
from loadcam.geometry import Rig, camera_from_config, pixel_from_load
from loadcam.render.pendulum import G, SphericalPendulum
from loadcam.types import Attitude


def test_pendulum_small_swing_period_and_energy() -> None:
    length = 1.0
    p = SphericalPendulum(length, math.radians(3), 0.0)
    dt, t = 1.0 / 500, 0.0
    e0 = p.energy_per_kg()
    crossings = []
    prev = p.r[0]
    while t < 10.0:
        p.step(dt, substeps=1)
        t += dt
        if prev > 0 >= p.r[0]:
            crossings.append(t)
        prev = p.r[0]
        assert abs(np.linalg.norm(p.r) - length) < 1e-12
    period = float(np.mean(np.diff(crossings)))
    # 2 pi sqrt(L/g), with the finite-amplitude correction (1 + theta0^2/16)
    expect = 2 * math.pi * math.sqrt(length / G) * (1 + math.radians(3) ** 2 / 16)
    assert period == pytest.approx(expect, rel=2e-4)
    assert abs(p.energy_per_kg() - e0) < 1e-6 * G * length


def test_pendulum_hangs_back_when_the_pivot_accelerates() -> None:
    # accelerating north at a: the load hangs south, tilted atan(a / g)
    a = 2.0
    tilt = math.atan(a / G)
    p = SphericalPendulum(1.0, tilt, math.pi)  # start at the equilibrium, towards south
    for _ in range(300):
        p.step(0.01, np.array([a, 0.0, 0.0]))
    assert p.r[0] < 0
    assert math.atan2(-p.r[0], p.r[2]) == pytest.approx(tilt, abs=1e-6)


def _meta(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "meta.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("kind", ["swing", "hard", "fixed", "random"])
def test_render_writes_a_recording(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / kind
    assert main(["render", "--out", str(out), "--kind", kind, "--frames", "6", "--seed", "4"]) == 0
    assert "wrote 6 frames" in capsys.readouterr().out
    cfg = load_config(out / "config.yaml")
    assert cfg.mount.gimbal == ("fixed" if kind == "fixed" else "level")
    cam = camera_from_config(cfg.camera)
    meta = _meta(out)
    assert [m["seq"] for m in meta] == list(range(6))
    dts = np.diff([m["t_capture_ns"] for m in meta])
    assert all(abs(d - 1e9 / 30) <= 1 for d in dts)
    for m in meta:
        img = cv2.imread(str(out / m["file"]))
        assert img is not None and img.shape == (480, 640, 3)
        att = Attitude.from_seq(m["attitude_rad"])
        if kind == "fixed":
            assert m["gimbal_rad"] == [0.0, 0.0]
        truth = m["truth"]
        assert set(truth) >= {"pixel", "load_ned_m", "visible", "visible_fraction", "swing_rad"}
        assert math.hypot(*truth["load_ned_m"]) == pytest.approx(cfg.load.cable_length_m)
        px = pixel_from_load(truth["load_ned_m"], Rig.from_config(cfg, cam), att, m["gimbal_rad"])
        if px is None:
            assert truth["pixel"] is None
        else:
            assert truth["pixel"] == pytest.approx(list(px), abs=1e-9)


def test_render_is_deterministic(tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert (
            main(
                [
                    "render",
                    "--out",
                    str(tmp_path / name),
                    "--kind",
                    "hard",
                    "--frames",
                    "3",
                    "--seed",
                    "9",
                ]
            )
            == 0
        )
    assert (tmp_path / "a" / "meta.jsonl").read_text() == (
        tmp_path / "b" / "meta.jsonl"
    ).read_text()
    for f in ("000000.jpg", "000002.jpg"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()


def test_swing_kind_moves_like_a_pendulum(tmp_path: Path) -> None:
    out = tmp_path / "s"
    assert (
        main(["render", "--out", str(out), "--kind", "swing", "--frames", "90", "--seed", "1"]) == 0
    )
    sw = np.array([m["truth"]["swing_rad"] for m in _meta(out)])
    # a 1 m pendulum (period ~2 s) swinging ~20 deg: each angle changes sign within 3 s
    for k in range(2):
        assert (np.diff(np.sign(sw[:, k])) != 0).any()
    assert np.degrees(np.abs(sw)).max() < 40


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--kind", "swing", "--frames", "0"], "--frames"),
        (["--kind", "swing", "--quality", "0"], "--quality"),
        (["--kind", "swing", "--seed", "-1"], "--seed"),
    ],
)
def test_render_bad_input(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["render", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_render_refuses_to_overwrite_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    assert main(["render", "--out", str(out), "--kind", "swing", "--frames", "2"]) == 0
    assert main(["render", "--out", str(out), "--kind", "swing", "--frames", "2"]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["render", "--out", str(out), "--kind", "fixed", "--frames", "1", "--force"]) == 0
    assert len(_meta(out)) == 1 and sorted(p.name for p in out.glob("*.jpg")) == ["000000.jpg"]


def test_render_bad_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("load: {cable_length_m: -3}\n")
    assert (
        main(["render", "--out", str(tmp_path / "o"), "--kind", "swing", "--config", str(bad)]) == 2
    )
    assert "cable_length_m" in capsys.readouterr().err


def test_render_command_line(tmp_path: Path) -> None:
    exe = [sys.executable, "-m", "loadcam"]
    help_run = subprocess.run(
        [*exe, "render", "--help"], capture_output=True, text=True, timeout=60
    )
    assert help_run.returncode == 0 and "--kind" in help_run.stdout
    run = subprocess.run(
        [
            *exe,
            "render",
            "--out",
            str(tmp_path / "c"),
            "--kind",
            "fixed",
            "--frames",
            "3",
            "--format",
            "png",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert "render fixed: 3/3 frames" in run.stderr
    assert sorted(p.name for p in (tmp_path / "c").glob("*.png")) == [
        "000000.png",
        "000001.png",
        "000002.png",
    ]
