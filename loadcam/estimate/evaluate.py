"""Issue 13's evaluation of the camera-free estimators, from the simulator's logs of the
camera-off scenarios (``loadcam sim --scenario step_camera_off_10,...``).

Per run, over the window the camera was off (``t_dropout_start_s`` .. ``t_dropout_end_s``
in ``scenario.json``), against the simulator's truth (``truth.csv``: the load vector,
attachment -> load) interpolated to each control step of the controller's black box:

* each estimator's mean squared error of the load's position relative to the attachment
  point, north (x) and east (y), m^2, as in thesis tab. 7.4, with ``coverage``: the share of
  the window's steps it had an estimate for. ``used`` is what the controller flew on
  (``swing_source`` = model), ``physics`` and ``esn`` each estimator on its own (the
  black box logs both every step);
* the share of the window flown on the model and with the swing term off (source none);
* the RMS swing (truth, degrees) over the window and over the manoeuvre, and the same for
  the run without swing-free control (``loadcam.sim.scenarios.CAMERA_OFF_BASELINES``) over
  the same times from the manoeuvre's start: their ratio is how much of the damping the
  fallback kept.

The thesis' figures are beside them (``THESIS_MSE_M2``, tab. 7.4: on-board, 10 s).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.estimate.pendulum import vector_from_angles

# thesis tab. 7.4: real-time on-board MSE of the slung load's position, 10 s, m^2 (x, y)
THESIS_MSE_M2: dict[str, tuple[float, float]] = {
    "ESN": (0.0704, 0.0447),
    "BPTT": (0.0447, 0.0287),
    "RTRL": (0.0231, 0.0091),
}
ESTIMATORS: dict[str, tuple[str, str]] = {
    "used": ("swing_n_rad", "swing_e_rad"),
    "physics": ("phys_n_rad", "phys_e_rad"),
    "esn": ("esn_n_rad", "esn_e_rad"),
}
TARGET_WINDOW_S = 10
TARGET_SWING_RATIO = 0.6  # "cuts the figure-of-eight RMS swing by >= 40 %"
# the estimate flown must cover the window but its first steps, where the vision filter's
# estimate of the last frames is still fresh (the stream is stale after 3 frames)
TARGET_COVERAGE = 0.95


def _num(row: Mapping[str, str], col: str) -> float:
    v = row.get(col, "")
    return float(v) if v not in ("", None) else math.nan


def _rms_swing(truth: Mapping[str, np.ndarray], lo_s: float, hi_s: float) -> float | None:
    sel = (truth["t_s"] >= lo_s) & (truth["t_s"] <= hi_s)
    if not np.any(sel):
        return None
    return float(np.sqrt(np.mean(truth["swing_deg"][sel] ** 2)))


def window_figures(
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
            an, ae = _num(r, cn), _num(r, ce)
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
    from loadcam.sim import report

    result: dict[str, Any] = {}
    for name in names:
        folder = out_dir / name
        if not (folder / "scenario.json").is_file():
            continue
        meta = json.loads((folder / "scenario.json").read_text(encoding="utf-8"))
        truth = report.read_log(folder / "truth.csv")
        rows = report.read_blackbox(folder / "blackbox") if (folder / "blackbox").is_dir() else []
        fig = window_figures(truth, rows, meta)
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
            btruth = report.read_log(out_dir / base / "truth.csv")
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


def targets(camera_off: Mapping[str, Any]) -> list[dict[str, Any]]:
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


def format_lines(camera_off: Mapping[str, Any]) -> list[str]:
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
