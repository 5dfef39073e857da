"""``loadcam train`` on black boxes the simulator's controller wrote (``loadcam sim
--fast``: real physics, the controller's own step function and black box), the model it
writes flown in a camera-off run, and the command's errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import free_port

from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig, Config, from_dict
from loadcam.estimate import model
from loadcam.sim import report, scenarios
from loadcam.sim.fast import run_fast


def loadcam(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Black boxes of two runs with vision (seed 5), as training data."""
    root = tmp_path_factory.mktemp("train")
    cfg = from_dict(Config, {"sim": {"seed": 5}})
    for name in ("circle", "circle_no_swing_free"):
        run_fast(cfg, scenarios.get(name), root / name, vision="model")
    return root


@pytest.fixture(scope="module")
def trained(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("model") / "swing.npz"
    proc = loadcam("train", "--logs", str(logs), "--out", str(out), "--reservoir", "40")
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_train_writes_a_model_that_learned_the_swing(trained: tuple[Path, str]) -> None:
    path, stdout = trained
    m = model.load(path, model.Vehicle.from_config(Config()))
    assert m.reservoir.size == 40
    # validated on the run it was not fitted on (circle without swing-free control: the
    # swing's RMS there is ~0.13 rad per axis)
    assert m.meta and "circle_no_swing_free" in " ".join(m.meta.get("trained_on", []))
    assert max(m.validation_rmse_rad[:2]) < 0.05, m.validation_rmse_rad
    assert 0.0 < m.physics_error_rate_rad_s < 0.05
    assert "validation RMS angle" in stdout and "physics predictor" in stdout


def test_a_camera_off_run_flies_on_the_model_and_never_past_its_bound(
    trained: tuple[Path, str], tmp_path: Path
) -> None:
    path, _ = trained
    bound = 0.05  # tighter than the default, so the run reaches it
    cfg = from_dict(
        Config,
        {"sim": {"seed": 9}, "estimate": {"model": str(path), "max_error_rad": bound}},
    )
    sc = scenarios.get("step_camera_off_10")
    run_fast(cfg, sc, tmp_path / sc.name, vision="model")
    meta = json.loads((tmp_path / sc.name / "scenario.json").read_text())
    assert "echo state network (40 units" in meta["swing_fallback"]
    rows = report.read_blackbox(tmp_path / sc.name / "blackbox")
    used = [r for r in rows if r["swing_source"] == "model"]
    assert used, "the model was never used"
    assert {r["swing_model"] for r in used} <= {"physics", "esn"}
    assert all(float(r["swing_error_rad"]) <= bound for r in used)
    for r in rows:  # past the bound: not flown, and the swing term is off
        errs = [float(r[c]) for c in ("phys_error_rad", "esn_error_rad") if r[c]]
        if r["swing_source"] != "vision" and errs and min(errs) > bound:
            assert r["swing_source"] == "none" and r["swing_about_n_rad"] == ""
    fig = report.camera_off_report(tmp_path, [sc.name], {})[sc.name]
    assert fig["window_s"] == pytest.approx(10.0, abs=0.05)
    assert fig["share_model"] > 0.5
    # the estimate flown, against the simulator's truth: well inside the thesis' figures
    assert fig["used"]["mse_x_m2"] < 0.0231 and fig["used"]["mse_y_m2"] < 0.0091


def _strip_columns(src: Path, dst: Path, drop: set[str]) -> None:
    with src.open(newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, c in enumerate(rows[0]) if c not in drop]
    dst.parent.mkdir(parents=True, exist_ok=True)
    with dst.open("w", newline="") as f:
        csv.writer(f).writerows([[r[i] for i in keep] for r in rows])


def test_train_errors_are_one_line(logs: Path, tmp_path: Path) -> None:
    cases = [
        (["--logs", str(tmp_path / "nope")], "not a directory"),
        (["--logs", str(tmp_path / "empty")], "no black-box CSV files"),
        (["--logs", str(logs), "--reservoir", "5"], "--reservoir must be in 10..2000"),
        (["--logs", str(logs), "--holdout", "1"], "--holdout must be >= 2"),
    ]
    (tmp_path / "empty").mkdir()
    old = tmp_path / "old" / "run" / "control-old.csv"
    src = next((logs / "circle" / "blackbox").glob("*.csv"))
    _strip_columns(src, old, {"vel_n", "vel_e", "vel_d", "pose_t_ns"})
    cases.append((["--logs", str(tmp_path / "old")], "written before loadcam.estimate"))
    few = tmp_path / "few" / "run" / "control-few.csv"
    few.parent.mkdir(parents=True)
    few.write_text("".join(src.read_text().splitlines(keepends=True)[:300]))
    cases.append((["--logs", str(tmp_path / "few")], "too few vision-valid rows"))
    for args, message in cases:
        proc = loadcam("train", *args, "--out", str(tmp_path / "m.npz"))
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (args, proc.stderr)
    assert not (tmp_path / "m.npz").exists()
    assert loadcam("train", "--help").returncode == 0


def test_the_controller_process_refuses_a_corrupt_model_and_runs(tmp_path: Path) -> None:
    """``loadcam control`` over a real bus: the reason on its log, the loop running, and
    ``control/state`` saying where the swing estimate comes from."""
    bad = tmp_path / "swing.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    port = free_port()
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(
        json.dumps(
            {
                "vehicle": {"id": "esttest"},
                "bus": {"listen": [f"tcp/127.0.0.1:{port}"], "connect": []},
                "estimate": {"model": str(bad)},
            }
        )
    )
    session = open_session(BusConfig(), listen=[], connect=[f"tcp/127.0.0.1:{port}"])
    bus = Bus(session, "esttest")
    states = bus.queue("control/state", maxsize=1024)
    try:
        proc = loadcam(
            "control",
            "--config",
            str(cfg),
            "--fc",
            "sim",
            "--duration",
            "4",
            "--no-blackbox",
            timeout=120,
        )
        seen = [m.msg for m in states.drain() if m.msg is not None]
    finally:
        session.close()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    log = proc.stdout + proc.stderr
    assert f"model refused: {bad}: not a readable model file" in log, log
    assert "camera-free swing fallback: physics predictor" in log
    assert seen, "no control/state on the bus"
    assert all(s.swing_source == "none" for s in seen)  # no load, no vision, no anchor yet
