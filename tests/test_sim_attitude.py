"""The ANGLE-mode step-response figures (loadcam/sim/attitude.py): the fit recovers known
second-order responses, the step figures follow their definitions, and the simulator's
angle-mode model shows the parameters it is configured with."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from loadcam.config import Config
from loadcam.sim import attitude as at

T = np.arange(0.0, 1.5, 0.002)


def test_second_order_step_matches_the_textbook_peak() -> None:
    for zeta in (0.2, 0.5, 0.8):
        y = at.second_order_step(T, 20.0, zeta)
        overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
        assert float(y.max()) - 1.0 == pytest.approx(overshoot, abs=2e-3)
        t_peak = math.pi / (20.0 * math.sqrt(1 - zeta * zeta))
        assert float(T[np.argmax(y)]) == pytest.approx(t_peak, abs=0.004)
    over = at.second_order_step(T, 10.0, 1.5)  # overdamped: no overshoot, still reaches 1
    assert float(over.max()) <= 1.0 + 1e-9 and over[-1] == pytest.approx(1.0, abs=1e-2)
    assert at.second_order_step(np.array([-0.1, 0.0]), 10.0, 0.5) == pytest.approx(
        [0.0, 0.0], abs=1e-12
    )
    grid = at._step_grid(T, np.array([20.0]), np.array([0.5, 1.0, 1.5]))
    for j, zeta in enumerate((0.5, 1.0, 1.5)):
        assert grid[0, j] == pytest.approx(at.second_order_step(T, 20.0, zeta), abs=1e-5)


@pytest.mark.parametrize(
    ("delay", "omega", "zeta", "gain"), [(0.02, 18.0, 0.3, 1.02), (0.035, 24.0, 0.77, 1.0)]
)
def test_fit_recovers_a_known_response(
    delay: float, omega: float, zeta: float, gain: float
) -> None:
    rng = np.random.default_rng(3)
    y = 2.0 + 8.0 * gain * at.second_order_step(T - delay, omega, zeta)
    y = y + rng.normal(0.0, 0.02, T.size)
    d, w, z, k, rms = at.fit_step(T, y, 2.0, 10.0)
    assert d == pytest.approx(delay, abs=0.003)
    assert w == pytest.approx(omega, rel=0.05)
    assert z == pytest.approx(zeta, rel=0.06)
    assert k == pytest.approx(gain, abs=0.01)
    assert rms < 0.05


def test_step_figures_follow_their_definitions() -> None:
    y = 10.0 * at.second_order_step(T - 0.02, 18.0, 0.3)
    f = at.step_figures(T, y, "roll", 0.0, 10.0)
    z = y / 10.0
    assert f.delay_s == pytest.approx(float(T[np.argmax(z >= 0.1)]))
    assert f.rise_s == pytest.approx(float(T[np.argmax(z >= 0.9)] - T[np.argmax(z >= 0.1)]))
    assert f.overshoot == pytest.approx(math.exp(-math.pi * 0.3 / math.sqrt(1 - 0.09)), abs=0.01)
    assert f.gain == pytest.approx(1.0, abs=0.01)
    assert f.settling_s is not None and 0.3 < f.settling_s < 1.0
    down = at.step_figures(T, 10.0 - y, "pitch", 10.0, 0.0, fit=False)  # a step down
    assert down.overshoot == pytest.approx(f.overshoot, abs=1e-9)
    never = at.step_figures(T, np.zeros_like(T), "roll", 0.0, 10.0, fit=False)
    assert never.delay_s is None and never.rise_s is None and never.overshoot is None


def test_the_plan_maps_angles_to_sticks_as_angle_mode_reads_them() -> None:
    assert at.rc_for(at.StepSegment("roll", 6.0), 30.0) == (1600, 1500)  # roll right: stick high
    assert at.rc_for(at.StepSegment("pitch", 6.0), 30.0) == (1500, 1400)  # nose up: stick low
    plan = at.default_plan((5.0, 10.0))
    assert {s.axis for s in plan} == {"roll", "pitch"} and plan[-1].angle_deg == 0.0


def test_the_model_shows_the_configured_angle_mode_dynamics() -> None:
    cfg = Config()
    cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, attitude_omega_rad_s=20.0, attitude_damping=0.5)
    )
    fits = at.run_model(cfg, [at.StepSegment("roll", 8.0), at.StepSegment("roll", 0.0)])
    assert len(fits) == 2
    for f in fits:
        assert f.fit_omega_rad_s == pytest.approx(20.0, rel=0.05)
        assert f.fit_zeta == pytest.approx(0.5, rel=0.06)
        assert f.fit_delay_s < 0.005 and f.gain == pytest.approx(1.0, abs=0.01)
    m = at.summary(fits)
    assert m["steps"] == 2 and m["overshoot"] == pytest.approx(0.16, abs=0.02)
    text = at.table({"sim model": fits})
    assert "median" in text and "sim model" in text


def test_the_command_prints_and_writes_the_model_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from loadcam.cli import main

    out = tmp_path / "rep.json"
    assert (
        main(["sim", "--attitude-response", "--out", str(tmp_path), "--report-json", str(out)]) == 0
    )
    assert "sim model" in capsys.readouterr().out
    rep = json.loads(out.read_text())["attitude_response"]
    assert list(rep) == ["sim model"] and rep["sim model"]["median"]["steps"] == 12
    cfg = Config()
    assert rep["sim model"]["median"]["fit_omega_rad_s"] == pytest.approx(
        cfg.sim.attitude_omega_rad_s, rel=0.05
    )
