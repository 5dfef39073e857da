"""The report's figures on logs with known answers: a damped swing written through the
simulator's own CSV log, read back, and measured; the tracker error against the truth."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from loadcam.sim import logs, report, sitl

PERIOD = 1.85
TAU = 2.0  # decay time constant of the synthetic swing, s
AMP = 10.0  # deg


def write_run(
    folder: Path,
    *,
    amp_deg: float = AMP,
    tau_s: float = TAU,
    t_step: float = 3.0,
    t_total: float = 15.0,
) -> None:
    """A run whose swing (about east) is ``amp exp(-(t - t_step)/tau) sin(...)`` after the
    step, 0 before; the vehicle sits 0.1 m east of its reference all along."""
    folder.mkdir(parents=True, exist_ok=True)
    log = logs.CsvLog(folder / "truth.csv", logs.TRUTH_COLUMNS)
    w = 2 * math.pi / PERIOD
    for i in range(int(t_total * 100) + 1):
        t = i / 100
        a = (
            0.0
            if t < t_step
            else math.radians(amp_deg)
            * math.exp(-(t - t_step) / tau_s)
            * math.sin(w * (t - t_step))
        )
        log.write(
            {
                "t_s": t,
                "t_ns": 1_000_000_000 + i * 10_000_000,
                "phase": "settle" if t < t_step else "after",
                "qn": 0.0,
                "qe": 0.1,
                "qd": -1.8,
                "ln": math.sin(a),
                "le": 0.0,
                "ld": math.cos(a),
                "swing_n_rad": 0.0,
                "swing_e_rad": a,
                "swing_deg": abs(math.degrees(a)),
                "ref_n": 0.0,
                "ref_e": 0.0,
                "ref_d": -1.8,
            }
        )
    log.close()
    meta = {
        "swing_free": True,
        "period_s": PERIOD,
        "cable_length_m": 1.0,
        "t_release_s": 1.0,
        "t_release_ns": 1_000_000_000 + 100 * 10_000_000,
        "t_manoeuvre_start_s": t_step,
        "t_manoeuvre_end_s": t_step,
    }
    (folder / "scenario.json").write_text(json.dumps(meta))


def envelope_settling(amp: float, tau: float) -> float:
    return tau * math.log(amp / report.SETTLED_DEG)


def test_swing_figures_of_a_known_damped_swing(tmp_path: Path) -> None:
    write_run(tmp_path)
    f = report.scenario_figures(tmp_path)
    # the first peak of exp(-t/tau) sin(w t) is where tan(w t) = w tau
    w = 2 * math.pi / PERIOD
    t_peak = math.atan(w * TAU) / w
    first_peak = AMP * math.exp(-t_peak / TAU) * math.sin(w * t_peak)
    assert f["peak_swing_deg"] == pytest.approx(first_peak, rel=0.01)
    # residual: the largest swing 5 s .. 5 s + 1.5 T after the step, below the envelope there
    assert f["residual_swing_deg"] == pytest.approx(AMP * math.exp(-5.0 / TAU), rel=0.15)
    assert f["residual_swing_deg"] < AMP * math.exp(-5.0 / TAU)
    # settles when the envelope crosses 2 degrees (peaks fall below a little earlier)
    assert (
        envelope_settling(AMP, TAU) - PERIOD / 2
        <= f["settling_s"]
        <= envelope_settling(AMP, TAU) + 0.01
    )
    assert f["tracking_rms_m"] == pytest.approx(0.1)
    assert f["swing_free"] is True


def test_a_swing_that_never_settles_has_no_settling_time(tmp_path: Path) -> None:
    write_run(tmp_path, tau_s=1e6)
    f = report.scenario_figures(tmp_path)
    assert f["settling_s"] is None
    assert f["residual_swing_deg"] == pytest.approx(AMP, rel=0.01)


def test_no_swing_settles_at_once(tmp_path: Path) -> None:
    write_run(tmp_path, amp_deg=0.0)
    f = report.scenario_figures(tmp_path)
    assert f["settling_s"] == 0.0 and f["peak_swing_deg"] == 0.0


def test_estimator_error_against_the_truth_at_capture_time(tmp_path: Path) -> None:
    write_run(tmp_path)
    truth = logs.read_log(tmp_path / "truth.csv")
    log = logs.CsvLog(tmp_path / "track.csv", logs.TRACK_COLUMNS)
    for k in range(300):
        t_cap = 1_000_000_000 + 200 * 10_000_000 + k * 33_000_000
        sw_e = float(np.interp(t_cap, truth["t_ns"], truth["swing_e_rad"]))
        valid = k % 10 != 0  # every tenth frame a miss
        log.write(
            {
                "t_rx_ns": t_cap + 50_000_000,
                "seq": k,
                "t_capture_ns": t_cap,
                "valid": valid,
                "swing_n_rad": math.radians(0.5) if valid else math.nan,  # a 0.5 deg bias
                "swing_e_rad": sw_e if valid else math.nan,
                "latency_ms": 50.0,
            }
        )
    log.close()
    f = report.scenario_figures(tmp_path)
    assert f["estimator_rms_deg"] == pytest.approx(0.5, abs=0.01)
    assert f["detection_rate"] == pytest.approx(0.9)
    assert f["latency_ms_p50"] == pytest.approx(50.0)


def test_a_torn_last_line_is_skipped(tmp_path: Path) -> None:
    write_run(tmp_path)
    path = tmp_path / "truth.csv"
    n = len(logs.read_log(path)["t_s"])
    with path.open("a") as f:
        f.write("99.0,123,aft")  # the writer killed mid-row
    assert len(logs.read_log(path)["t_s"]) == n


def test_comparisons_and_targets() -> None:
    sc = {
        "step": {
            "residual_swing_deg": 0.5,
            "rms_swing_deg": 1.0,
            "peak_swing_deg": 5.0,
            "settling_s": 2.805999999999999,
            "detection_rate": 0.9031,
        },
        "step_no_swing_free": {
            "residual_swing_deg": 5.0,
            "rms_swing_deg": 4.0,
            "peak_swing_deg": 10.0,
        },
        "figure8": {"residual_swing_deg": 1.0, "rms_swing_deg": 3.0, "peak_swing_deg": 8.0},
        "figure8_no_swing_free": {
            "residual_swing_deg": 4.0,
            "rms_swing_deg": 5.0,
            "peak_swing_deg": 20.0,
        },
    }
    from loadcam.sim.scenarios import COMPARISONS

    rep = {"scenarios": sc, "comparisons": report.comparisons(sc, COMPARISONS)}
    assert rep["comparisons"]["step"]["residual_swing_ratio"] == pytest.approx(0.1)
    assert "circle" not in rep["comparisons"]
    met = {t["name"]: t["met"] for t in report.targets(rep)}
    # issue 12: step <= 0.10, settling <= 3 s, figure-of-eight <= 0.35
    assert met == {
        "step residual swing ratio": True,
        "step swing settling": True,
        "figure8 RMS swing ratio": False,
    }
    text = report.format_report({**rep, "targets": report.targets(rep)})
    assert "NOT MET" in text and "step_no_swing_free" in text
    # figures are printed to their precision, with units (not 2.805999999999999)
    assert "target step swing settling: 2.81 s (want <= 3 s) -> MET" in text
    assert "90.3%" in text and "2.805999" not in text
    # a run with the config's cable 20 % off: the step may reach 0.15; the identified
    # length is checked against the simulated cable
    sc["step"].update(
        cable_length_m=1.0,
        true_cable_length_m=0.8,
        pendulum_error=0.03,
        pendulum_length_m=0.824,
        pendulum_length_sd_m=0.01,
        pendulum_damping=0.01,
        pendulum_first_ready_s=4.0,
        pendulum_within_5pct_from_s=5.0,
        residual_swing_deg=0.6,
    )
    rep = {"scenarios": sc, "comparisons": report.comparisons(sc, COMPARISONS)}
    got = {t["name"]: (t["want"], t["met"]) for t in report.targets(rep)}
    assert got["step residual swing ratio"] == ("<= 0.15", True)
    assert got["step identified cable length error"] == ("<= 0.05", True)
    assert "pendulum identified L = 0.824" in report.format_report(rep)


def test_pendulum_figures() -> None:
    rows = [[i * 1e8, 1.3 if i < 50 else 1.02, 0.01, 0.0, i >= 40] for i in range(100)]
    f = report.pendulum_figures(rows, 1.0, 0.0)
    assert f["pendulum_error"] == pytest.approx(0.02)
    assert f["pendulum_first_ready_s"] == pytest.approx(4.0)
    assert f["pendulum_within_5pct_from_s"] == pytest.approx(5.0)
    assert report.pendulum_figures(rows, 1.0, 1e12) == {}


def test_controller_figures_from_its_black_box(tmp_path: Path) -> None:
    """A black box whose swing estimate is the truth 50 ms late, with one failsafe row:
    the delay is recovered and the failsafe is a finding."""
    write_run(tmp_path)
    truth = logs.read_log(tmp_path / "truth.csv")
    bb = tmp_path / "blackbox"
    bb.mkdir()
    with (bb / "control-1.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_ns", "mode", "swing_about_n_rad", "swing_about_e_rad", "events"])
        for i, t_ns in enumerate(range(2_100_000_000, 15_000_000_000, 10_000_000)):
            late = float(np.interp(t_ns - 50_000_000, truth["t_ns"], truth["swing_e_rad"]))
            mode = "failsafe" if i == 500 else "swing_free_loiter"
            w.writerow([t_ns, mode, 0.0, late, "mode:a>b:bus" if i == 500 else ""])
        f.write("15000000000,swing_free_lo")  # a torn last line
    f = report.scenario_figures(tmp_path)
    assert f["controller_swing_delay_ms"] == pytest.approx(50.0, abs=5.0)
    assert f["controller_unexpected_modes"] == ["failsafe"]
    assert f["controller_events"] == ["mode:a>b:bus"]


def test_firmware_summary_names_the_causes_of_long_gaps_and_the_pose_source(tmp_path: Path):
    """A firmware run's scenario.json (as the runner writes it) -> the summary's host
    figures -> the report line the user reads."""
    meta = {
        "fc": {"kind": "betaflight-sitl", "pose_from": "bridge (SCHED_FIFO 20)"},
        "control_status": {
            "counters": {
                "rc_gaps_over_100ms": 3,
                "rc_gaps_over_100ms_steal": 2,
                "rc_gaps_over_100ms_other": 1,
                "max_rc_gap_ms": 121.0,
                "gc_max_pause_ms": 0.4,
            }
        },
        "sitl": {
            "fdm_gaps_over_100ms": 1,
            "fdm_gaps_over_100ms_runnable": 1,
            "host_steal_s": 0.31,
            "rt_share": 0.95,
            "poses": 900,
            "max_pose_gap_ms": 104.2,
            "gc_max_pause_ms": 0.0,
        },
        "counters": {"max_pose_gap_s": 9.0},  # the world's: not the pose source here
    }
    (tmp_path / "scenario.json").write_text(json.dumps(meta))
    f = sitl.flight_summary(tmp_path)
    assert f is not None
    assert f["rc_gap_causes"] == {"steal": 2, "runnable": 0, "other": 1}
    assert f["fdm_gap_causes"] == {"steal": 0, "runnable": 1, "other": 0}
    assert f["max_pose_gap_ms"] == 104.2 and f["pose_from"] == "bridge (SCHED_FIFO 20)"
    text = report.host_stall_text(f)
    assert "vehicle/pose from the bridge (SCHED_FIFO 20), longest gap 104 ms" in text
    assert "RC steal 2, other 1; FDM runnable 1; steal 0.31 s" in text
    assert "real-time share 95%" in text and "control 0.4 ms" in text
    assert "kernel.sched_rt_runtime_us" in text  # a gap waited runnable: say what to check
    meta["sitl"] = {"rt_share": None}  # uncapped, and the world published the pose
    del meta["fc"]["pose_from"]
    (tmp_path / "scenario.json").write_text(json.dumps(meta))
    f = sitl.flight_summary(tmp_path)
    assert f is not None and f["max_pose_gap_ms"] == 9000.0
    text = report.host_stall_text(f)
    assert "from the simulator" in text and "uncapped" in text and "FDM -" in text
    assert "sched_rt_runtime_us" not in text
