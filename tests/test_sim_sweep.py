"""The robustness sweep (loadcam.sim.sweep): the axes change what they say, the table and
the CSV are written from the runs' reports."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest

from loadcam.config import Config
from loadcam.sim import sweep
from loadcam.sim.world import params_from_config, true_cable_length_m


def test_axes_change_the_right_things() -> None:
    cfg = Config()
    wrong = sweep.AXES["error"].apply(cfg, -0.2)
    assert true_cable_length_m(wrong) == pytest.approx(1.0)  # the simulated cable
    assert wrong.load.cable_length_m == pytest.approx(0.8)  # what the controller is told
    assert params_from_config(wrong).cable_length_m == pytest.approx(1.0)
    heavy = sweep.AXES["mass"].apply(cfg, 0.30)
    p = params_from_config(heavy)
    assert p.load_mass_kg / p.vehicle_mass_kg == pytest.approx(0.30)
    assert p.vehicle_mass_kg == pytest.approx(params_from_config(cfg).vehicle_mass_kg)
    assert sweep.AXES["latency"].apply(cfg, 120).camera.latency_ms == 120
    assert sweep.AXES["fps"].apply(cfg, 15).camera.fps == 15
    assert sweep.AXES["gust"].apply(cfg, 0.5).sim.gust_sigma_m_s == 0.5
    assert sweep.axes_list("all") == list(sweep.AXES)
    with pytest.raises(ValueError, match="--sweep takes"):
        sweep.axes_list("cable,wind")


def test_run_sweep_writes_the_table(tmp_path: Path) -> None:
    seen: list[tuple[float, float]] = []

    def fake_point(cfg: Config, folder: Path) -> dict[str, Any]:
        seen.append((cfg.load.cable_length_m, true_cable_length_m(cfg)))
        ratio = 0.05 * cfg.load.cable_length_m
        return {
            "scenarios": {
                "step": {
                    "settling_s": 2.0,
                    "cable_length_m": cfg.load.cable_length_m,
                    "true_cable_length_m": true_cable_length_m(cfg),
                },
                "step_no_swing_free": {"pendulum_length_m": true_cable_length_m(cfg) * 1.01},
                "figure8": {"tracking_rms_m": 0.3},
            },
            "comparisons": {
                "step": {"residual_swing_ratio": ratio},
                "figure8": {"rms_swing_ratio": 0.3},
            },
        }

    rows = sweep.run_sweep(
        Config(), ["cable", "error"], tmp_path, fake_point, say=lambda _: None, plots=False
    )
    assert [r["value"] for r in rows] == [0.5, 1.0, 2.0, 3.0, -0.2, -0.1, 0.1, 0.2]
    assert seen[4] == pytest.approx((0.8, 1.0))
    with (tmp_path / "sweep.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 8 and float(table[3]["step_ratio"]) == pytest.approx(0.15)
    assert float(table[0]["identified_length_m"]) == pytest.approx(0.505)
    md = (tmp_path / "sweep.md").read_text()
    assert md.startswith("| axis | value | step_ratio") and md.count("\n") == 10
