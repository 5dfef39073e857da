"""``loadcam sim`` and ``loadcam demo`` on the command line: help, bad input (exit 2 with a
one-line reason), and the in-process ``--fast`` driver end to end on a simulated clock."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def loadcam(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize("command", ["sim", "demo"])
def test_help(command: str) -> None:
    proc = loadcam(command, "--help")
    assert proc.returncode == 0
    assert "--out" in proc.stdout


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--scenario", ","], "--scenario needs"),
        (["--after-s", "2"], "--after-s must be >= 5"),
        (["--settle-s", "-1"], "--settle-s must be in 0..600"),
        (["--cable-length", "0"], "--cable-length"),
        (["--config", "/nonexistent/x.yaml"], "cannot read config"),
        (["--realtime", "--fast"], "not allowed with argument"),
    ],
)
def test_bad_input_exits_2_with_a_one_line_reason(args: list[str], reason: str) -> None:
    proc = loadcam("sim", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert reason in lines[-1]
    assert len([ln for ln in lines if ln.startswith("loadcam sim")]) <= 1


def test_fast_step_pair_on_a_simulated_clock(tmp_path: Path) -> None:
    """The same scenario script, world, simulated FC and controller_step, in one process:
    swing-free control must cut the residual swing here too."""
    report = tmp_path / "r.json"
    proc = loadcam(
        "sim",
        "--fast",
        "--scenario",
        "step,step_no_swing_free",
        "--settle-s",
        "1",
        "--after-s",
        "6",
        "--out",
        str(tmp_path),
        "--report-json",
        str(report),
        "--no-plots",
    )
    assert proc.returncode == 0, proc.stderr[-1500:]
    rep = json.loads(report.read_text())
    assert rep["driver"].startswith("fast")
    sf, plain = rep["scenarios"]["step"], rep["scenarios"]["step_no_swing_free"]
    assert sf["residual_swing_deg"] < 0.5 * plain["residual_swing_deg"]
    assert sf["estimator_rms_deg"] < 1.0  # the tracker pipeline on rendered frames


def _processes_mentioning(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (from /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            pids.append(int(entry.name))
    return pids


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_tears_the_children_down(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", "sim", "--scenario", "step", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C as from a terminal: a test run started in the background by a shell (`&`)
        # inherits SIGINT ignored, and Python then raises no KeyboardInterrupt for it.
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 60
        children: list[int] = []
        truth = out / "step" / "truth.csv"
        while time.monotonic() < deadline:  # until tracker and controller are running
            children = [p for p in _processes_mentioning(str(out / "step" / "config.yaml"))]
            # The children can be up before the first truth row is written.
            if len(children) >= 2 and truth.exists() and truth.stat().st_size > 5000:
                break
            time.sleep(0.2)
        assert len(children) >= 2, "the children did not start"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-800:]
    assert "interrupted" in err.splitlines()[-1]
    # The children may still be exiting (or being reaped) a moment after the parent.
    deadline = time.monotonic() + 20
    left = _processes_mentioning(str(out / "step" / "config.yaml"))
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = _processes_mentioning(str(out / "step" / "config.yaml"))
    assert left == []
    meta = json.loads((out / "step" / "scenario.json").read_text())
    assert set(meta["exit_codes"]) == {"track", "control"}


def test_fast_figures_match_the_golden() -> None:
    """The seeded --fast figures, to a tight tolerance (``make golden`` rewrites them when
    the controller or the simulator changes on purpose)."""
    from loadcam.tools.sim_golden import GOLDEN, figures

    want = json.loads(GOLDEN.read_text())
    got = figures()
    assert set(got) == set(want)
    for name, figs in want.items():
        for key, value in figs.items():
            assert got[name][key] == pytest.approx(value, rel=1e-6, abs=1e-9), (
                f"{name}.{key}: {got[name][key]} != golden {value} (intended? make golden)"
            )
    # and what the figures mean: swing-free control cuts the residual swing
    assert got["step"]["residual_swing_deg"] < 0.2 * got["step_no_swing_free"]["residual_swing_deg"]
