"""The figures and plots of the ``loadcam sim`` report, computed from the simulator's own
logs only (truth and tracker CSV).

The logs' format is :mod:`loadcam.sim.logs`.

Figures (per scenario; swing in degrees, from the truth):

* ``peak_swing_deg``: the largest swing from the manoeuvre's start on;
* ``residual_swing_deg``: the largest swing in ``[end + 5 s, end + 5 s + 1.5 T]``
  (T = the pendulum period: at least one full swing is inside the window);
* ``settling_s``: time from the manoeuvre's end until the swing stays below 2°; ``None``
  when it does not stay below for at least one period T before the log ends;
* ``rms_swing_deg``: RMS swing during a trajectory (manoeuvre start to end), or from the
  step or push to the end of the log;
* ``rms_dynamic_swing_deg``: for trajectories, the same for the swing beyond the lean the
  reference path demands (:func:`dynamic_swing_deg`); for steps and pushes the swing;
* ``tracking_rms_m``: RMS distance vehicle - reference from the manoeuvre's start on;
* ``estimator_rms_deg``: RMS of the tracker's swing error (both axes, vector norm)
  against the truth interpolated to each frame's capture time, valid estimates only;
  ``detection_rate``: valid / all load messages after release (the load in the air);
  ``detection_rate_all_frames``: the same over every frame, also while the load stands
  on the ground (the tracker's own log counts these);
* ``slack_s``: how long the cable was slack while airborne (from the hover on);
* from the controller's black box (real-time runs): the modes it flew and its events,
  ``controller_unexpected_modes`` (failsafe, manual: a finding), its swing estimate's RMS
  error against the truth and the delay that best aligns the two
  (``controller_swing_delay_ms``, positive = behind the truth).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from loadcam import plot
from loadcam.estimate.pendulum import vector_from_angles
from loadcam.sim.logs import read_log

SETTLED_DEG = 2.0
RESIDUAL_AFTER_S = 5.0


def _window_max(t: np.ndarray, v: np.ndarray, lo: float, hi: float) -> float | None:
    sel = (t >= lo) & (t <= hi)
    return float(np.max(v[sel])) if np.any(sel) else None


def dynamic_swing_deg(truth: Mapping[str, np.ndarray]) -> np.ndarray:
    """The swing beyond what the reference path demands: the angle between the cable and
    the direction a load carried along the reference would hang in, ``g - a_ref``
    (a_ref by central differences of the reference). On a circle a load must lean in by
    ``atan(a/g)``; only the rest is swing the controller could remove."""
    t = truth["t_s"]
    if len(t) < 3:
        return np.zeros(len(t))
    acc = [np.gradient(np.gradient(truth[k], t), t) for k in ("ref_n", "ref_e")]
    g = 9.80665
    hang = np.stack([-acc[0], -acc[1], np.full(len(t), g)])
    cable = np.stack([truth["ln"], truth["le"], truth["ld"]])
    cos = np.sum(hang * cable, axis=0) / (
        np.linalg.norm(hang, axis=0) * np.maximum(np.linalg.norm(cable, axis=0), 1e-9)
    )
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def swing_figures(
    truth: Mapping[str, np.ndarray], t_start: float, t_end: float, period_s: float
) -> dict[str, Any]:
    """Peak, residual, settling time and RMS swing, tracking RMS (module docstring)."""
    t, swing = truth["t_s"], truth["swing_deg"]
    sel = t >= t_start
    # RMS swing: while flying a trajectory, else from the step or push to the log's end
    rms_sel = (sel & (t <= t_end)) if t_end - t_start >= 1.0 else sel
    after = t >= t_end
    res_lo = t_end + RESIDUAL_AFTER_S
    residual = _window_max(t, swing, res_lo, res_lo + 1.5 * period_s)
    if not np.any(after):
        settling = None
    else:
        above = np.nonzero(after & (swing >= SETTLED_DEG))[0]
        if len(above) == 0:
            settling = 0.0
        elif above[-1] == len(t) - 1 or t[-1] - t[above[-1]] < period_s:
            settling = None  # still swinging (or not long enough below) when the log ends
        else:
            settling = float(t[above[-1] + 1] - t_end)
    err = np.stack(
        [truth["qn"] - truth["ref_n"], truth["qe"] - truth["ref_e"], truth["qd"] - truth["ref_d"]]
    )[:, sel]
    # a step's reference jumps (no finite acceleration): there the swing is all dynamic
    dyn = dynamic_swing_deg(truth) if t_end - t_start >= 1.0 else swing
    return {
        "peak_swing_deg": float(np.max(swing[sel])) if np.any(sel) else None,
        "rms_dynamic_swing_deg": float(np.sqrt(np.mean(dyn[rms_sel] ** 2)))
        if np.any(rms_sel)
        else None,
        "residual_swing_deg": residual,
        "settling_s": settling,
        "rms_swing_deg": float(np.sqrt(np.mean(swing[rms_sel] ** 2))) if np.any(rms_sel) else None,
        "tracking_rms_m": float(np.sqrt(np.mean(np.sum(err**2, axis=0)))) if np.any(sel) else None,
    }


def estimator_figures(
    truth: Mapping[str, np.ndarray], track: Mapping[str, np.ndarray], t_release_ns: float
) -> dict[str, Any]:
    """The tracker's swing error against the truth at each frame's capture time."""
    t_cap = track["t_capture_ns"]
    use = t_cap >= t_release_ns
    n_all = int(np.sum(use))
    valid = use & (track["valid"] > 0.5)
    t_truth = truth["t_ns"]
    if n_all == 0 or len(t_truth) < 2:
        return {"estimator_rms_deg": None, "detection_rate": None, "frames": n_all}
    inside = valid & (t_cap >= t_truth[0]) & (t_cap <= t_truth[-1])
    out: dict[str, Any] = {
        "frames": n_all,
        "detection_rate": float(np.sum(valid)) / n_all,
        # every frame, also on the ground before take-off (what the tracker's log says)
        "detection_rate_all_frames": float(np.mean(track["valid"] > 0.5)),
    }
    if not np.any(inside):
        out["estimator_rms_deg"] = None
        return out
    tn = np.interp(t_cap[inside], t_truth, truth["swing_n_rad"])
    te = np.interp(t_cap[inside], t_truth, truth["swing_e_rad"])
    dn = track["swing_n_rad"][inside] - tn
    de = track["swing_e_rad"][inside] - te
    out["estimator_rms_deg"] = math.degrees(float(np.sqrt(np.mean(dn**2 + de**2))))
    lat = track["latency_ms"][use]
    lat = lat[np.isfinite(lat)]
    out["latency_ms_p50"] = float(np.median(lat)) if len(lat) else None
    return out


AUTOMATIC_MODES = ("position_hold", "swing_free_loiter", "swing_free_trajectory")


def read_blackbox(folder: Path) -> list[dict[str, str]]:
    """The rows of the controller's black-box CSVs in ``folder`` (rotated files in order;
    torn lines dropped)."""
    rows: list[dict[str, str]] = []
    for path in sorted(folder.glob("*.csv")):
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            n = len(reader.fieldnames or [])
            rows += [r for r in reader if len(r) == n and None not in r.values()]
    return rows


def controller_figures(
    truth: Mapping[str, np.ndarray],
    rows: Sequence[Mapping[str, str]],
    t_lo_ns: float,
    t_hi_ns: float,
) -> dict[str, Any]:
    """From the controller's black box, while airborne: the modes it flew (any outside the
    automatic ones is a finding), its mode/arm events, and its swing estimate (the pendulum
    filter predicted to each loop) against the truth: RMS error and the delay that best
    aligns it with the truth (positive = behind the truth)."""
    use = [r for r in rows if r.get("t_ns") and t_lo_ns <= float(r["t_ns"]) <= t_hi_ns]
    modes = sorted({r["mode"] for r in use})
    events = [f"{r['events']}" for r in use if r.get("events")]
    out: dict[str, Any] = {
        "controller_modes": modes,
        "controller_unexpected_modes": [m for m in modes if m not in AUTOMATIC_MODES],
        "controller_events": events,
    }
    est = [
        (float(r["t_ns"]), float(r["swing_about_n_rad"]), float(r["swing_about_e_rad"]))
        for r in use
        if r.get("swing_about_n_rad") not in (None, "")
        and r.get("swing_about_e_rad") not in (None, "")
    ]
    if len(est) < 10:
        out.update({"controller_swing_rms_deg": None, "controller_swing_delay_ms": None})
        return out
    t_est = np.array([e[0] for e in est])
    en = np.array([e[1] for e in est])
    ee = np.array([e[2] for e in est])

    def rms_at(shift_ns: float) -> float:
        # truth.csv's swing_n_rad / swing_e_rad are about north / about east, as the
        # black box's swing_about_n_rad / swing_about_e_rad
        tn = np.interp(t_est - shift_ns, truth["t_ns"], truth["swing_n_rad"])
        te = np.interp(t_est - shift_ns, truth["t_ns"], truth["swing_e_rad"])
        return math.degrees(float(np.sqrt(np.mean((en - tn) ** 2 + (ee - te) ** 2))))

    shifts = np.arange(-300, 301, 5) * 1e6
    errors = [rms_at(s) for s in shifts]
    out["controller_swing_rms_deg"] = rms_at(0.0)
    out["controller_swing_delay_ms"] = float(shifts[int(np.argmin(errors))] / 1e6)
    return out


def scenario_figures(out_dir: Path) -> dict[str, Any]:
    """Every figure of one scenario run, recomputed from the logs in ``out_dir``."""
    meta = json.loads((out_dir / "scenario.json").read_text(encoding="utf-8"))
    truth = read_log(out_dir / "truth.csv")
    if "t_stop_s" in meta:  # the figures end where the scenario disarms
        keep = truth["t_s"] < meta["t_stop_s"]
        truth = {k: v[keep] for k, v in truth.items()}
    figures: dict[str, Any] = {"swing_free": bool(meta["swing_free"])}
    figures.update(
        swing_figures(
            truth, meta["t_manoeuvre_start_s"], meta["t_manoeuvre_end_s"], meta["period_s"]
        )
    )
    track_path = out_dir / "track.csv"
    if track_path.exists():
        figures.update(estimator_figures(truth, read_log(track_path), meta["t_release_ns"]))
    else:
        figures.update({"estimator_rms_deg": None, "detection_rate": None, "frames": 0})
    airborne = truth["t_s"] >= meta["t_release_s"]
    dt = (
        1.0 / max(len(truth["t_s"]) - 1, 1) * (truth["t_s"][-1] - truth["t_s"][0])
        if len(truth["t_s"]) > 1
        else 0.0
    )
    figures["slack_s"] = float(np.sum(truth["slack"][airborne] > 0.5) * dt)
    figures["cable_length_m"] = meta["cable_length_m"]
    true_m = meta.get("true_cable_length_m") or meta["cable_length_m"]
    figures["true_cable_length_m"] = true_m
    pend = meta.get("pendulum_id")
    if pend is None and (out_dir / "blackbox").is_dir():
        pend = _pendulum_from_blackbox(read_blackbox(out_dir / "blackbox"))
    if pend:
        figures.update(pendulum_figures(pend, true_m, meta["t_release_ns"]))
    if "driver" not in meta and "lag_ms" in truth:  # real time: how well it kept up
        lag = truth["lag_ms"][airborne]
        figures["sim_max_lag_ms"] = float(np.max(lag)) if len(lag) else None
        counters = meta.get("counters", {})
        figures["sim_pauses"] = int(counters.get("pauses", 0))
        figures["sim_paused_s"] = float(counters.get("paused_s", 0.0))
    if (out_dir / "blackbox").is_dir() and len(truth["t_ns"]) > 1:
        figures.update(
            controller_figures(
                truth, read_blackbox(out_dir / "blackbox"), meta["t_release_ns"], truth["t_ns"][-1]
            )
        )
    return figures


def _pendulum_from_blackbox(rows: Sequence[Mapping[str, str]]) -> list[list[Any]]:
    out: list[list[Any]] = []
    for r in rows:
        if r.get("pend_length_m"):
            out.append(
                [
                    float(r["t_ns"]),
                    float(r["pend_length_m"]),
                    float(r.get("pend_length_sd_m") or "nan"),
                    float(r.get("pend_damping") or "nan"),
                    r.get("pend_ready") == "1",
                ]
            )
    return out


def pendulum_figures(
    rows: Sequence[Sequence[Any]], true_length_m: float, t_release_ns: float
) -> dict[str, Any]:
    """The controller's identified pendulum against the simulated cable: the last
    estimate, its error, when it was first ready and from when on it stayed within 5 %."""
    use = [r for r in rows if r[0] >= t_release_ns]
    if not use:
        return {}
    last = use[-1]
    err = [abs(r[1] / true_length_m - 1.0) for r in use]
    ready = [r for r in use if r[4]]
    within = None
    for i in range(len(use) - 1, -1, -1):
        if err[i] > 0.05 or not use[i][4]:
            within = (use[i + 1][0] - t_release_ns) / 1e9 if i + 1 < len(use) else None
            break
    else:
        within = (use[0][0] - t_release_ns) / 1e9
    return {
        "pendulum_length_m": float(last[1]),
        "pendulum_length_sd_m": float(last[2]),
        "pendulum_damping": float(last[3]),
        "pendulum_ready": bool(last[4]),
        "pendulum_error": float(err[-1]),
        "pendulum_first_ready_s": (ready[0][0] - t_release_ns) / 1e9 if ready else None,
        "pendulum_within_5pct_from_s": within,
    }


def comparisons(
    scenarios: Mapping[str, Mapping[str, Any]], pairs: Mapping[str, tuple[str, str]]
) -> dict[str, Any]:
    """With / without swing-free ratios of the residual and RMS swing, for the pairs run."""
    out: dict[str, Any] = {}
    for name, (with_sf, without) in pairs.items():
        a, b = scenarios.get(with_sf), scenarios.get(without)
        if a is None or b is None:
            continue
        row: dict[str, Any] = {}
        for key in (
            "residual_swing_deg",
            "rms_swing_deg",
            "rms_dynamic_swing_deg",
            "peak_swing_deg",
        ):
            va, vb = a.get(key), b.get(key)
            row[key.replace("_deg", "_ratio")] = (
                va / vb if isinstance(va, float) and isinstance(vb, float) and vb > 0 else None
            )
        out[name] = row
    return out


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}{unit}"
    return f"{v}{unit}"


def _pct(v: Any) -> str:
    return "n/a" if v is None else f"{100.0 * v:.1f}%"


def format_report(report: Mapping[str, Any]) -> str:
    """The report as a few lines of text (what ``loadcam sim`` prints)."""
    lines = [f"flight controller: {report['fc']}"] if report.get("fc") else []
    lines += [
        f"{'scenario':<22} {'sf':>3} {'peak':>7} {'resid5s':>8} {'settle':>7} {'rms':>6} "
        f"{'track':>7} {'est':>6} {'det':>6}"
    ]
    for name, f in report.get("scenarios", {}).items():
        lines.append(
            f"{name:<22} {_fmt(f.get('swing_free')):>3} {_fmt(f.get('peak_swing_deg'), '°'):>7} "
            f"{_fmt(f.get('residual_swing_deg'), '°'):>8} {_fmt(f.get('settling_s'), 's'):>7} "
            f"{_fmt(f.get('rms_swing_deg'), '°'):>6} {_fmt(f.get('tracking_rms_m'), 'm'):>7} "
            f"{_fmt(f.get('estimator_rms_deg'), '°'):>6} {_pct(f.get('detection_rate')):>6}"
        )
    for name, f in report.get("scenarios", {}).items():
        if "controller_modes" in f:
            lines.append(
                f"  {name}: controller swing estimate {_fmt(f.get('controller_swing_rms_deg'), '°')} RMS "
                f"vs truth, delay {_fmt(f.get('controller_swing_delay_ms'), ' ms')}; modes "
                f"{','.join(f['controller_modes'])}"
                + (
                    f"; UNEXPECTED {','.join(f['controller_unexpected_modes'])}"
                    if f["controller_unexpected_modes"]
                    else ""
                )
                + (
                    f"; host stalls: the world paused {f['sim_pauses']}x, {f['sim_paused_s']:.2f} s"
                    if f.get("sim_pauses")
                    else ""
                )
            )
    for name, f in (report.get("firmware_in_the_loop") or {}).items():
        loop = f.get("loop_hz_armed") or {}
        lines.append(
            f"  {name}: firmware {f.get('firmware')}: armed {_fmt(f.get('arming_delay_s'), ' s')} "
            f"after control/arm; controller loop (RC out = fresh attitude in) "
            f"{_fmt(loop.get('min'))}/{_fmt(loop.get('median'))}/{_fmt(loop.get('max'))} Hz "
            f"min/median/max while armed; SET_RAW_RC gaps > 100 ms: "
            f"{f.get('rc_gaps_over_100ms')} (longest {_fmt(f.get('max_rc_gap_ms'), ' ms')}); "
            f"FDM {_fmt(f.get('fdm_hz'), ' Hz')} (lowest 1 s window {_fmt(f.get('fdm_hz_min_1s'))}), "
            f"longest gap {_fmt(f.get('max_fdm_gap_ms'), ' ms')}, gaps > 100 ms: "
            f"{f.get('fdm_gaps_over_100ms')}; bridge paused {f.get('bridge_pauses')}x "
            f"({_fmt(f.get('bridge_paused_s'), ' s')}), slowest step {_fmt(f.get('max_step_ms'), ' ms')}, "
            f"state to the world within {_fmt(f.get('max_state_delay_ms'), ' ms')}; scheduling "
            + ", ".join(f"{k} {v}" for k, v in (f.get("scheduling") or {}).items())
        )
        lines.append(f"  {name}: {host_stall_text(f)}")
    for name, f in report.get("scenarios", {}).items():
        if f.get("pendulum_length_m") is not None:
            lines.append(
                f"  {name}: pendulum identified L = {f['pendulum_length_m']:.3f} "
                f"± {f['pendulum_length_sd_m']:.3f} m (cable {f['true_cable_length_m']:g} m, "
                f"config {f['cable_length_m']:g} m: error {f['pendulum_error']:.1%}), damping "
                f"{f['pendulum_damping']:.3f}, first ready {_fmt(f['pendulum_first_ready_s'], ' s')}"
                f" after release, within 5 % from {_fmt(f['pendulum_within_5pct_from_s'], ' s')}"
            )
    for name, c in report.get("comparisons", {}).items():
        lines.append(
            f"{name}: residual swing with/without swing-free = {_fmt(c.get('residual_swing_ratio'))}, "
            f"RMS swing ratio = {_fmt(c.get('rms_swing_ratio'))}, "
            f"RMS dynamic swing ratio = {_fmt(c.get('rms_dynamic_swing_ratio'))}"
        )
    lines += camera_off_lines(report.get("camera_off", {}))
    for t in report.get("targets", []):
        value = _fmt(t["value"], t.get("unit", ""))
        lines.append(
            f"target {t['name']}: {value} (want {t['want']}) -> {'MET' if t['met'] else 'NOT MET'}"
        )
    return "\n".join(lines)


COLUMN_LEGEND = (
    ("sf", "swing-free control on (yes) or off (no)"),
    ("peak", "largest swing (cable angle from the vertical) from the manoeuvre on"),
    ("resid5s", "largest swing 5 s after the manoeuvre ends, over 1.5 pendulum periods"),
    ("settle", f"time from the manoeuvre's end until the swing stays below {SETTLED_DEG:g}°"),
    ("rms", "RMS swing from the manoeuvre on"),
    ("track", "RMS distance of the vehicle from its reference path"),
    ("est", "RMS error of the tracker's swing angles against the simulator's truth"),
    ("det", "frames with a valid detection while the load is in the air"),
)


def format_legend(report: Mapping[str, Any]) -> str:
    """What the table's columns mean (printed under it), with the tracker's detection rate
    over every frame as its own log counts it."""
    lines = ["columns:"] + [f"  {name:<8} {text}" for name, text in COLUMN_LEGEND]
    rates = [
        f"{name} {_pct(f['detection_rate_all_frames'])}"
        for name, f in report.get("scenarios", {}).items()
        if f.get("detection_rate_all_frames") is not None
    ]
    if rates:
        lines.append(
            "  (det over every frame, also with the load still on the ground, as the tracker's "
            f"log counts: {', '.join(rates)})"
        )
    return "\n".join(lines)


def describe_outputs(report: Mapping[str, Any], command: str = "loadcam") -> str:
    """Where the plots and logs are, what each plot shows and how to look again."""
    out = Path(str(report.get("out_dir", ".")))
    lines: list[str] = []
    plots = report.get("plots") or []
    if plots:
        lines.append("plots:")
        for p in plots:
            name = Path(p).name
            if name.endswith("_top.png"):
                what = (
                    "reference (dashed), vehicle (blue) and load (red) paths: a top view, or "
                    "for a step (a move north only) the side view, north against height"
                )
            elif name.endswith("_swing.png"):
                what = (
                    f"top: the swing about east against time, the ±{SETTLED_DEG:g}° band is "
                    "'settled'; bottom: the vehicle's north position"
                )
            else:
                what = ""
            lines.append(f"  {p}" + (f": {what}" if what else ""))
    elif report.get("plots_skipped"):
        lines.append(f"plots skipped: {report['plots_skipped']}")
    runs = [n for n in report.get("scenarios", {}) if (out / n).is_dir()]
    if runs:
        lines.append(
            "logs: "
            + ", ".join(f"{out / n}/" for n in runs)
            + " (config, track.log and control.log, truth.csv, track.csv, blackbox/)"
        )
        first = out / runs[0]
        boxes = sorted((first / "blackbox").glob("control-*.csv"))
        box = str(boxes[0]) if boxes else f"{first}/blackbox/control-*.csv"
        lines.append(
            "look again: the controller's black box, mode by mode, and its plot (position, "
            f"setpoint, swing, RC): {command} replay {box} --plot {first}/replay.png"
        )
        lines.append(
            f"  the report from the logs: {command} sim --recompute --out {out} "
            f"--scenario {','.join(runs)}"
        )
    lines.append("  more: loadcam/sim/README.md (the simulator, the scenarios, every figure)")
    return "\n".join(lines)


def targets(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Issue 12's targets checked against the measured figures (only those measurable):
    step residual ratio <= 0.10 (<= 0.15 with the cable length off), swing settling
    <= 3 s, figure-of-eight RMS swing ratio <= 0.35, the identified length within 5 %."""
    out: list[dict[str, Any]] = []
    sc = report.get("scenarios", {})
    comp = report.get("comparisons", {})
    wrong = any(
        abs((f.get("true_cable_length_m") or 0) / (f.get("cable_length_m") or 1) - 1) > 1e-6
        for f in sc.values()
        if f.get("true_cable_length_m")
    )
    limit = 0.15 if wrong else 0.10

    def add(name: str, value: Any, want: str, met: bool, unit: str = "") -> None:
        row = {"name": name, "value": value, "want": want, "met": met}
        out.append({**row, "unit": unit} if unit else row)

    ratio = comp.get("step", {}).get("residual_swing_ratio")
    if ratio is not None:
        add("step residual swing ratio", round(ratio, 3), f"<= {limit:g}", ratio <= limit)
    step = sc.get("step")
    if step is not None:
        s = step.get("settling_s")
        add("step swing settling", s, "<= 3 s", s is not None and s <= 3.0, " s")
    r8 = comp.get("figure8", {}).get("rms_swing_ratio")
    if r8 is not None:
        add("figure8 RMS swing ratio", round(r8, 3), "<= 0.35", r8 <= 0.35)
    for name, f in sc.items():
        err = f.get("pendulum_error")
        if err is not None:
            add(f"{name} identified cable length error", round(err, 3), "<= 0.05", err <= 0.05)
    return out


# --------------------------------------------------------------------------- camera off
#
# Issue 13's evaluation of the camera-free estimators, from the simulator's logs of the
# camera-off scenarios (``loadcam sim --scenario step_camera_off_10,...``).
#
# Per run, over the window the camera was off (``t_dropout_start_s`` .. ``t_dropout_end_s``
# in ``scenario.json``), against the simulator's truth (``truth.csv``: the load vector,
# attachment -> load) interpolated to each control step of the controller's black box:
#
# * each estimator's mean squared error of the load's position relative to the attachment
#   point, north (x) and east (y), m^2, as in thesis tab. 7.4, with ``coverage``: the share of
#   the window's steps it had an estimate for. ``used`` is what the controller flew on
#   (``swing_source`` = model), ``physics`` and ``esn`` each estimator on its own (the
#   black box logs both every step);
# * the share of the window flown on the model and with the swing term off (source none);
# * the RMS swing (truth, degrees) over the window and over the manoeuvre, and the same for
#   the run without swing-free control (``loadcam.sim.scenarios.CAMERA_OFF_BASELINES``) over
#   the same times from the manoeuvre's start: their ratio is how much of the damping the
#   fallback kept.
#
# The thesis' figures are beside them (``THESIS_MSE_M2``, tab. 7.4: on-board, 10 s).

# thesis tab. 7.4: real-time on-board MSE of the slung load's position, 10 s, m^2 (x, y)
THESIS_MSE_M2: dict[str, tuple[float, float]] = {
    "ESN": (0.0704, 0.0447),
    "BPTT": (0.0447, 0.0287),
    "RTRL": (0.0231, 0.0091),
}
ESTIMATORS: dict[str, tuple[str, str]] = {
    # (angle_n, angle_e) in the estimator's order: angle_n = atan2(n, d) = about east
    "used": ("swing_about_e_rad", "swing_about_n_rad"),
    "physics": ("phys_n_rad", "phys_e_rad"),
    "esn": ("esn_n_rad", "esn_e_rad"),
}
TARGET_WINDOW_S = 10
TARGET_SWING_RATIO = 0.6  # "cuts the figure-of-eight RMS swing by >= 40 %"
# the estimate flown must cover the window but its first steps, where the vision filter's
# estimate of the last frames is still fresh (the stream is stale after 3 frames)
TARGET_COVERAGE = 0.95


def _cell_number(row: Mapping[str, str], col: str) -> float:
    v = row.get(col, "")
    return float(v) if v not in ("", None) else math.nan


def _rms_swing(truth: Mapping[str, np.ndarray], lo_s: float, hi_s: float) -> float | None:
    sel = (truth["t_s"] >= lo_s) & (truth["t_s"] <= hi_s)
    if not np.any(sel):
        return None
    return float(np.sqrt(np.mean(truth["swing_deg"][sel] ** 2)))


def camera_off_window(
    truth: Mapping[str, np.ndarray],
    rows: Sequence[Mapping[str, str]],
    meta: Mapping[str, Any],
) -> dict[str, Any] | None:
    """The camera-off window's figures of one run (module docstring), or None when the run
    had no camera-off window."""
    if "t_dropout_start_s" not in meta or "t_dropout_end_s" not in meta:
        return None
    t_lo, t_hi = float(meta["t_dropout_start_s"]), float(meta["t_dropout_end_s"])
    t_hi = min(t_hi, float(meta.get("t_stop_s", t_hi)))
    length = float(meta["cable_length_m"])
    sel = (truth["t_s"] >= t_lo) & (truth["t_s"] <= t_hi)
    if not np.any(sel):
        return None
    ns_lo, ns_hi = float(truth["t_ns"][sel][0]), float(truth["t_ns"][sel][-1])
    use = [r for r in rows if r.get("t_ns") and ns_lo <= float(r["t_ns"]) <= ns_hi]
    out: dict[str, Any] = {
        "window_s": round(t_hi - t_lo, 3),
        "steps": len(use),
        "thesis_mse_m2": {k: list(v) for k, v in THESIS_MSE_M2.items()},
    }
    if not use:
        return out
    t = np.array([float(r["t_ns"]) for r in use])
    true_n = np.interp(t, truth["t_ns"], truth["ln"])
    true_e = np.interp(t, truth["t_ns"], truth["le"])
    sources = [r.get("swing_source", "") for r in use]
    out["share_model"] = sources.count("model") / len(use)
    out["share_none"] = sources.count("none") / len(use)
    out["share_vision"] = sources.count("vision") / len(use)
    for name, (cn, ce) in ESTIMATORS.items():
        est = []
        for i, r in enumerate(use):
            if name == "used" and r.get("swing_source") != "model":
                continue
            an, ae = _cell_number(r, cn), _cell_number(r, ce)
            if math.isfinite(an) and math.isfinite(ae):
                v = vector_from_angles(an, ae, length)
                est.append((i, v[0], v[1]))
        if not est:
            out[name] = {"mse_x_m2": None, "mse_y_m2": None, "coverage": 0.0}
            continue
        idx = np.array([e[0] for e in est])
        en = np.array([e[1] for e in est])
        ee = np.array([e[2] for e in est])
        out[name] = {
            "mse_x_m2": float(np.mean((en - true_n[idx]) ** 2)),
            "mse_y_m2": float(np.mean((ee - true_e[idx]) ** 2)),
            "coverage": len(est) / len(use),
        }
    out["rms_swing_window_deg"] = _rms_swing(truth, t_lo, t_hi)
    return out


def camera_off_report(
    out_dir: Path, names: Sequence[str], baselines: Mapping[str, str]
) -> dict[str, Any]:
    """The camera-off figures of the runs in ``out_dir/<name>`` that had a window, with the
    swing ratios against their baseline run when it is in ``out_dir`` too."""
    result: dict[str, Any] = {}
    for name in names:
        folder = out_dir / name
        if not (folder / "scenario.json").is_file():
            continue
        meta = json.loads((folder / "scenario.json").read_text(encoding="utf-8"))
        truth = read_log(folder / "truth.csv")
        rows = read_blackbox(folder / "blackbox") if (folder / "blackbox").is_dir() else []
        fig = camera_off_window(truth, rows, meta)
        if fig is None:
            continue
        t0 = float(meta["t_manoeuvre_start_s"])
        trajectory = meta.get("kind") in ("circle", "figure8")
        fig["rms_swing_manoeuvre_deg"] = (
            _rms_swing(truth, t0, float(meta.get("t_manoeuvre_end_s", t0))) if trajectory else None
        )
        base = baselines.get(name)
        if base and (out_dir / base / "scenario.json").is_file():
            bmeta = json.loads((out_dir / base / "scenario.json").read_text(encoding="utf-8"))
            btruth = read_log(out_dir / base / "truth.csv")
            b0 = float(bmeta["t_manoeuvre_start_s"])
            lo = float(meta["t_dropout_start_s"]) - t0 + b0
            hi = float(meta["t_dropout_end_s"]) - t0 + b0
            b_win = _rms_swing(btruth, lo, hi)
            fig["baseline"] = base
            fig["baseline_rms_swing_window_deg"] = b_win
            w = fig.get("rms_swing_window_deg")
            fig["swing_ratio_window"] = w / b_win if w is not None and b_win else None
            m = fig.get("rms_swing_manoeuvre_deg")
            if m is not None and bmeta.get("t_manoeuvre_end_s") is not None:
                b_m = _rms_swing(btruth, b0, float(bmeta["t_manoeuvre_end_s"]))
                fig["baseline_rms_swing_manoeuvre_deg"] = b_m
                fig["swing_ratio_manoeuvre"] = m / b_m if b_m else None
        result[name] = fig
    return result


def camera_off_targets(camera_off: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Issue 13's targets, from the camera-off figures that were run."""
    rtrl = THESIS_MSE_M2["RTRL"]
    out: list[dict[str, Any]] = []
    for name, fig in camera_off.items():
        if not name.endswith(f"_camera_off_{TARGET_WINDOW_S}"):
            continue
        used = fig.get("used", {})
        mx, my = used.get("mse_x_m2"), used.get("mse_y_m2")
        if mx is not None and my is not None:
            out.append(
                {
                    "name": f"{name}: MSE x, y of the estimate flown (coverage "
                    f"{used.get('coverage', 0):.0%})",
                    "value": [round(mx, 5), round(my, 5)],
                    "want": f"< {rtrl[0]}, < {rtrl[1]} m^2 (thesis RTRL)",
                    "met": mx < rtrl[0]
                    and my < rtrl[1]
                    and used.get("coverage", 0) >= TARGET_COVERAGE,
                }
            )
        ratio = fig.get("swing_ratio_manoeuvre")
        if name.startswith("figure8") and ratio is not None:
            out.append(
                {
                    "name": f"{name}: figure-8 RMS swing vs position hold",
                    "value": round(ratio, 3),
                    "want": f"<= {TARGET_SWING_RATIO}",
                    "met": ratio <= TARGET_SWING_RATIO,
                }
            )
    return out


def host_stall_text(f: dict[str, Any]) -> str:
    """What the host did to a firmware run's real-time processes: the long gaps' causes
    (``steal``: the hypervisor took a CPU; ``runnable``: ready but not run — real-time
    throttling or a higher priority; docs/fc-setup.md §8) and the run's steal time."""

    def causes(c: Any) -> str:
        return ", ".join(f"{k} {v}" for k, v in (c or {}).items() if v) or "-"

    share = f.get("rt_share")
    gc_ms = f.get("gc_max_pause_ms") or {}
    return (
        f"vehicle/pose from the {f.get('pose_from') or 'simulator'}, longest gap "
        f"{_fmt(f.get('max_pose_gap_ms'), ' ms')}; "
        f"host: gaps > 100 ms by cause: RC {causes(f.get('rc_gap_causes'))}; FDM "
        f"{causes(f.get('fdm_gap_causes'))}; steal {_fmt(f.get('host_steal_s'), ' s')} "
        f"(all CPUs; {_fmt(f.get('steal_events'))} events >= 30 ms, longest "
        f"{_fmt(f.get('longest_steal_ms'), ' ms')}); real-time share {'uncapped' if share is None else f'{share:.0%}'}; "
        f"longest collector pause control {_fmt(gc_ms.get('control'), ' ms')}, "
        f"bridge {_fmt(gc_ms.get('bridge'), ' ms')}"
        + (
            " (ready but not run: real-time throttling, kernel.sched_rt_runtime_us? "
            "docs/fc-setup.md §8)"
            if any((f.get(k) or {}).get("runnable") for k in ("rc_gap_causes", "fdm_gap_causes"))
            else ""
        )
    )


def camera_off_lines(camera_off: Mapping[str, Any]) -> list[str]:
    """The camera-off figures as report lines."""
    if not camera_off:
        return []
    r = THESIS_MSE_M2
    lines = [
        "camera off: MSE of the load position (x north, y east) over the window, m^2; "
        f"thesis tab. 7.4 (10 s on board): RTRL {r['RTRL'][0]}/{r['RTRL'][1]}, "
        f"BPTT {r['BPTT'][0]}/{r['BPTT'][1]}, ESN {r['ESN'][0]}/{r['ESN'][1]}"
    ]

    def mse(d: Mapping[str, Any]) -> str:
        if not d or d.get("mse_x_m2") is None:
            return "n/a"
        return f"{d['mse_x_m2']:.2g}/{d['mse_y_m2']:.2g} ({d['coverage']:.0%})"

    for name, f in camera_off.items():
        ratio = f.get("swing_ratio_manoeuvre")
        win = f.get("swing_ratio_window")
        lines.append(
            f"  {name}: {f.get('window_s', 0):.1f} s; flown {mse(f.get('used', {}))}, "
            f"physics {mse(f.get('physics', {}))}, esn {mse(f.get('esn', {}))}; "
            f"model {f.get('share_model', 0):.0%}, off {f.get('share_none', 0):.0%}; "
            f"RMS swing vs {f.get('baseline', 'n/a')}: window "
            f"{'n/a' if win is None else f'{win:.3f}'}, manoeuvre "
            f"{'n/a' if ratio is None else f'{ratio:.3f}'}"
        )
    return lines


# --------------------------------------------------------------------------- plots


def _pyplot() -> Any:

    return plot.pyplot()


def _save(fig: Any, path: Path) -> Path:

    return plot.save(fig, path, dpi=90)


def straight_north(tr: Mapping[str, np.ndarray], sel: np.ndarray) -> bool:
    """Whether the reference moves along north only (a step): its top view would be a line."""
    span_e = float(np.ptp(tr["ref_e"][sel])) if np.any(sel) else 0.0
    span_n = float(np.ptp(tr["ref_n"][sel])) if np.any(sel) else 0.0
    return span_e < 0.05 * max(span_n, 1e-9) or span_e < 0.01


def plot_runs(runs: Mapping[str, Path], out_png_prefix: Path) -> list[Path]:
    """Top view (vehicle, load, reference; like thesis figs 7.33-7.36) and swing against
    time (like fig 7.28) for one or more runs (label -> run folder). Returns the PNGs.

    A manoeuvre along north only (a step) has a top view that is one line: its ``_top.png``
    is the side view instead (north against height), where the load's swing shows."""
    plt = _pyplot()
    logs = {
        label: (read_log(d / "truth.csv"), json.loads((d / "scenario.json").read_text()))
        for label, d in runs.items()
    }
    written: list[Path] = []

    fig, axes = plt.subplots(1, len(logs), figsize=(5.5 * len(logs), 5), squeeze=False)
    for ax, (label, (tr, meta)) in zip(axes[0], logs.items()):
        sel = (tr["t_s"] >= meta["t_release_s"]) & (tr["t_s"] < meta.get("t_stop_s", np.inf))
        side = straight_north(tr, sel)
        # (horizontal, vertical) of the reference, the vehicle and the load
        if side:
            pts = [
                (tr["ref_n"], -tr["ref_d"]),
                (tr["qn"], -tr["qd"]),
                (tr["qn"] + tr["ln"], -(tr["qd"] + tr["ld"])),
            ]
            ax.set_xlabel("north [m]")
            ax.set_ylabel("height [m]")
            ax.set_title(f"{label}: side view (looking west)")
        else:
            pts = [
                (tr["ref_e"], tr["ref_n"]),
                (tr["qe"], tr["qn"]),
                (tr["qe"] + tr["le"], tr["qn"] + tr["ln"]),
            ]
            ax.set_xlabel("east [m]")
            ax.set_ylabel("north [m]")
            ax.set_title(f"{label}: top view")
        for (x, y), style, lw, name in zip(
            pts, ("k--", "b-", "r-"), (1.0, 1.2, 1.0), ("reference", "vehicle", "load")
        ):
            ax.plot(x[sel], y[sel], style, lw=lw, label=name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    written.append(_save(fig, out_png_prefix.with_name(out_png_prefix.name + "_top.png")))

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, (tr, meta) in logs.items():
        t = tr["t_s"] - meta["t_manoeuvre_start_s"]
        sel = (tr["t_s"] >= meta["t_release_s"]) & (tr["t_s"] < meta.get("t_stop_s", np.inf))
        axes[0].plot(t[sel], np.degrees(tr["swing_e_rad"][sel]), lw=1.2, label=f"{label}")
        axes[1].plot(t[sel], tr["qn"][sel], lw=1.2, label=f"{label} vehicle north")
    axes[0].axhline(
        SETTLED_DEG, color="grey", lw=0.6, ls=":", label=f"±{SETTLED_DEG:g}°: settled (settle)"
    )
    axes[0].axhline(-SETTLED_DEG, color="grey", lw=0.6, ls=":")
    axes[0].set_ylabel("swing about east [deg]\n(load north of vehicle +)")
    axes[1].set_ylabel("north [m]")
    axes[1].set_xlabel("time from the manoeuvre [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    written.append(_save(fig, out_png_prefix.with_name(out_png_prefix.name + "_swing.png")))
    return written
