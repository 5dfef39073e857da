"""``loadcam train --logs DIR --out MODEL``: fit the camera-free swing model from black-box
logs where vision was valid.

Every black-box CSV under ``DIR`` (searched recursively; a rotated log's files are read in
name order as one run) is one run. The inputs are rebuilt row by row with the same code the
controller runs in flight (:func:`loadcam.estimate.features.step`), and the reservoir is run
over every row from the file's start, as in flight. The targets are the vision filter's
swing estimate (angles and rates) on the rows where the controller flew on vision from a
fresh measurement (``swing_source`` vision, not ``swing_bridged``), armed, in an automatic
mode, once the vehicle has been above ``--min-height-m``.

Runs are split into training and validation runs (every ``--holdout``-th run; a single run
is split 75/25 in time). A small grid of leak rates and ridge penalties is fitted on the
training runs and scored on the validation runs (the thesis tuned with CMA-ES; a grid is
enough for two parameters of a readout-only network); the best is refitted on all runs
and written with its *validation* RMS as its predicted error. The physics predictor's error
growth is measured on the same logs: open-loop runs from a vision state every
``ANCHOR_EVERY_S`` against what vision saw over the next ``HORIZON_S``.

Never evaluate on the runs you trained on: ``loadcam sim``'s camera-off report is meant for
runs made afterwards with other seeds.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.config import load_config, replace_section
from loadcam.control.blackbox import LogError, number, read_log
from loadcam.errors import CliError
from loadcam.estimate import esn, pendulum
from loadcam.estimate import features as ft
from loadcam.estimate.model import OUTPUTS, SwingModel, Vehicle, save

AUTOMATIC = ("position_hold", "swing_free_loiter", "swing_free_trajectory")
WASHOUT_ROWS = 200  # reservoir steps before the first target used
ANCHOR_EVERY_S = 0.5
HORIZON_S = 10.0
LEAKS = (0.1, 0.3, 1.0)
RIDGES = (1.0, 100.0, 1e4)


class TrainError(ValueError):
    """Logs that cannot train a model (the message says why)."""


@dataclass
class Run:
    name: str
    t_ns: np.ndarray  # (T,)
    inputs: np.ndarray  # (T, n_in)
    acc: np.ndarray  # (T, 3) measured acceleration, NED m/s^2
    targets: np.ndarray  # (T, 4), NaN where no vision target
    use: np.ndarray  # (T,) bool: a training target


def find_logs(folder: Path) -> list[list[Path]]:
    """The runs under ``folder``: black-box CSVs grouped by directory, in name order."""
    if not folder.is_dir():
        raise TrainError(f"--logs {folder}: not a directory")
    groups: dict[Path, list[Path]] = {}
    for path in sorted(folder.rglob("*.csv")):
        try:
            head = path.open(encoding="utf-8", errors="replace").readline()
        except OSError:
            continue
        if head.startswith("t_ns,") and ",mode," in head:
            groups.setdefault(path.parent, []).append(path)
    return [files for _, files in sorted(groups.items())]


def load_run(files: list[Path], vehicle: Vehicle, min_height_m: float) -> Run:
    """One run's inputs and targets from its black-box files (module docstring)."""
    rows: list[dict[str, str]] = []
    for f in files:
        log = read_log(f)
        missing = [c for c in ("vel_n", "pose_t_ns", "swing_source") if c not in log.columns]
        if missing:
            raise TrainError(
                f"{f}: black box without {', '.join(missing)} (written before loadcam.estimate)"
            )
        rows += log.rows
    max_angle = math.radians(vehicle.max_angle_deg)
    fs = ft.FeatureState()
    t = np.empty(len(rows))
    inputs = np.empty((len(rows), len(ft.FEATURES)))
    acc = np.empty((len(rows), 3))
    targets = np.full((len(rows), len(OUTPUTS)), np.nan)
    use = np.zeros(len(rows), dtype=bool)
    sent: tuple[float, float, float] | None = None
    flown = False
    for i, r in enumerate(rows):
        t[i] = number(r, "t_ns")
        vel = tuple(number(r, c) for c in ("vel_n", "vel_e", "vel_d"))
        pose_t = r.get("pose_t_ns", "")
        yaw = number(r, "yaw_rad")
        if not math.isfinite(yaw):
            yaw = number(r, "att_yaw_rad")
        att = (_or0(number(r, "roll_rad")), _or0(number(r, "pitch_rad")), _or0(yaw))
        fs, u = ft.step(
            fs,
            int(pose_t) if pose_t else None,
            vel if all(math.isfinite(v) for v in vel) else None,  # type: ignore[arg-type]
            att,
            sent,
            max_angle,
            vehicle.hover_throttle_us,
            (vehicle.mass_kg - vehicle.load_mass_kg, vehicle.load_mass_kg),
            vehicle.accel_filter_s,
        )
        inputs[i], acc[i] = u, fs.acc
        rc = tuple(number(r, c) for c in ("rc_roll", "rc_pitch", "rc_throttle"))
        sent = rc if all(math.isfinite(v) for v in rc) else None  # type: ignore[assignment]
        flown = flown or number(r, "pos_d") < -min_height_m
        # the estimator's order: angle_n = atan2(n, d) (about east), angle_e, rate_n, rate_e
        cols = ("swing_about_e_rad", "swing_about_n_rad")
        rates = ("swing_rate_about_e_rad_s", "swing_rate_about_n_rad_s")
        y = [number(r, c) for c in (*cols, *rates)]
        if (
            r.get("swing_source") == "vision"
            and "swing_bridged" not in r.get("flags", "").split("|")
            and all(math.isfinite(v) for v in y)
        ):
            targets[i] = y
            use[i] = flown and r.get("armed") == "1" and r.get("mode") in AUTOMATIC
    use[:WASHOUT_ROWS] = False
    return Run(str(files[0].parent), t, inputs, acc, targets, use)


def _or0(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def _split(runs: list[Run], holdout: int) -> tuple[list[Run], list[Run]]:
    if len(runs) >= 2:
        val = [r for i, r in enumerate(runs) if i % holdout == holdout - 1] or [runs[-1]]
        train = [r for r in runs if r not in val]
        return train, val
    (r,) = runs
    cut = int(0.75 * len(r.t_ns))
    a = Run(r.name + " [0:75%]", r.t_ns, r.inputs, r.acc, r.targets, r.use.copy())
    b = Run(r.name + " [75%:]", r.t_ns, r.inputs, r.acc, r.targets, r.use.copy())
    a.use[cut:] = False
    b.use[: cut + WASHOUT_ROWS] = False
    return [a], [b]


def _regressors(res: esn.Reservoir, runs: list[Run]) -> tuple[np.ndarray, np.ndarray]:
    s_all, y_all = [], []
    for r in runs:
        states = esn.run(res, r.inputs)
        s = esn.design(res, r.inputs, states)
        s_all.append(s[r.use])
        y_all.append(r.targets[r.use])
    return np.vstack(s_all), np.vstack(y_all)


def fit(
    runs: list[Run],
    vehicle: Vehicle,
    *,
    size: int = 100,
    rho: float = 0.9,
    input_scale: float = 0.5,
    density: float = 0.1,
    seed: int = 0,
    holdout: int = 4,
    vision_sigma_rad: float = 0.02,
    say: Any = print,
) -> SwingModel:
    """The model from ``runs`` (module docstring)."""
    train, val = _split(runs, holdout)
    n_train = sum(int(r.use.sum()) for r in train)
    n_val = sum(int(r.use.sum()) for r in val)
    if n_train < 10 * (1 + len(ft.FEATURES) + size) or n_val < 100:
        raise TrainError(
            f"too few vision-valid rows to train a {size}-unit network: {n_train} for training, "
            f"{n_val} for validation (need {10 * (1 + len(ft.FEATURES) + size)} and 100)"
        )
    all_in = np.vstack([r.inputs[r.use] for r in train])
    z_mean = all_in.mean(axis=0)
    z_scale = np.maximum(all_in.std(axis=0), 1e-3)
    best: tuple[float, float, float, np.ndarray] | None = None

    def reservoir(leak: float) -> esn.Reservoir:
        return esn.make_reservoir(
            len(ft.FEATURES),
            size,
            rho=rho,
            leak=leak,
            input_scale=input_scale,
            density=density,
            seed=seed,
            z_mean=z_mean,
            z_scale=z_scale,
        )

    for leak in LEAKS:
        res = reservoir(leak)
        s_tr, y_tr = _regressors(res, train)
        s_va, y_va = _regressors(res, val)
        for beta in RIDGES:
            ro = esn.fit_ridge(s_tr, y_tr, beta, n_direct=1 + len(ft.FEATURES))
            rmse = np.sqrt(np.mean((s_va @ ro.w_out.T - y_va) ** 2, axis=0))
            score = float(np.mean(rmse[:2] ** 2))
            say(
                f"  leak {leak:<5g} ridge {beta:<6g}: validation RMS angle n/e "
                f"{rmse[0]:.4f}/{rmse[1]:.4f} rad, rate n/e {rmse[2]:.3f}/{rmse[3]:.3f} rad/s"
            )
            if best is None or score < best[0]:
                best = (score, leak, beta, rmse)
    assert best is not None
    _, leak, beta, rmse = best
    say(f"chose leak {leak:g}, ridge {beta:g}; refitting on all {len(runs)} run(s)")
    res = reservoir(leak)
    s_all, y_all = _regressors(res, runs)
    readout = esn.fit_ridge(s_all, y_all, beta, n_direct=1 + len(ft.FEATURES))
    used_in = np.vstack([r.inputs[r.use] for r in runs])
    rate, table = physics_error_rate(runs, vehicle.cable_length_m, vision_sigma_rad)
    say(
        "physics predictor, open loop from vision: RMS angle error at "
        + ", ".join(f"{h:g} s {e:.3f}" for h, e in table)
        + f" rad -> growth {rate:.4f} rad/s"
    )
    return SwingModel(
        res,
        readout,
        used_in.min(axis=0),
        used_in.max(axis=0),
        vehicle,
        tuple(float(v) for v in rmse),
        rate,
        {
            "trained_on": [r.name for r in runs],
            "validated_on": [r.name for r in val],
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "esn": {"size": size, "rho": rho, "input_scale": input_scale, "ridge": beta},
        },
    )


def physics_error_rate(
    runs: list[Run], length_m: float, sigma0: float
) -> tuple[float, list[tuple[float, float]]]:
    """The physics predictor's error growth k (rad/s) fitted to ``sigma0^2 + (k h)^2`` over
    open-loop runs from vision states, and its RMS error at a few horizons h."""
    hs: list[float] = []
    es: list[float] = []
    for r in runs:
        idx = np.flatnonzero(r.use)
        if len(idx) == 0:
            continue
        next_anchor = r.t_ns[idx[0]]
        for i in idx:
            if r.t_ns[i] < next_anchor:
                continue
            next_anchor = r.t_ns[i] + ANCHOR_EVERY_S * 1e9
            y = r.targets[i]
            p = pendulum.start(y[0], y[1], y[2], y[3], length_m, int(r.t_ns[i]), sigma0)
            j = i + 1
            while j < len(r.t_ns) and (r.t_ns[j] - r.t_ns[i]) / 1e9 <= HORIZON_S:
                a = r.acc[j]
                p = pendulum.predict(p, int(r.t_ns[j]), (a[0], a[1], a[2]), length_m)
                if r.use[j]:
                    an, ae, _, _ = pendulum.angles(p)
                    hs.append((r.t_ns[j] - r.t_ns[i]) / 1e9)
                    es.append(0.5 * ((an - r.targets[j, 0]) ** 2 + (ae - r.targets[j, 1]) ** 2))
                j += 1
    if not hs:
        return 0.0, []
    h, e = np.array(hs), np.array(es)
    k2 = float(np.sum(h**2 * (e - sigma0**2)) / np.sum(h**4))
    table = []
    for lo, hi in ((0.5, 1.5), (1.5, 2.5), (4.5, 5.5), (9.0, 10.0)):
        sel = (h >= lo) & (h < hi)
        if np.any(sel):
            table.append(((lo + hi) / 2, float(np.sqrt(np.mean(e[sel])))))
    return math.sqrt(max(k2, 0.0)), table


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--logs",
        required=True,
        metavar="DIR",
        help="folder of black-box CSVs (searched recursively)",
    )
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.npz)")
    parser.add_argument(
        "--config", metavar="FILE", help="the vehicle config the model is for (default: built-in)"
    )
    parser.add_argument(
        "--cable-length", type=float, metavar="M", help="override load.cable_length_m"
    )
    parser.add_argument(
        "--reservoir", type=int, default=100, metavar="N", help="reservoir units (100)"
    )
    parser.add_argument("--seed", type=int, default=0, help="reservoir seed (0)")
    parser.add_argument(
        "--holdout", type=int, default=4, metavar="K", help="every K-th run validates (4)"
    )
    parser.add_argument(
        "--min-height-m",
        type=float,
        default=1.0,
        metavar="M",
        help="targets only once the vehicle has been this high (1.0)",
    )


def run(args: argparse.Namespace) -> int:

    if not 10 <= args.reservoir <= 2000:
        raise CliError(f"--reservoir must be in 10..2000, got {args.reservoir}")
    if args.holdout < 2:
        raise CliError(f"--holdout must be >= 2, got {args.holdout}")
    cfg = load_config(args.config)
    if args.cable_length is not None:
        cfg = replace_section(cfg, "load", {"cable_length_m": args.cable_length})
    vehicle = Vehicle.from_config(cfg)
    try:
        groups = find_logs(Path(args.logs))
        if not groups:
            raise TrainError(f"--logs {args.logs}: no black-box CSV files under it")
        runs = [load_run(files, vehicle, args.min_height_m) for files in groups]
        print(
            f"{len(runs)} run(s), {sum(int(r.use.sum()) for r in runs)} vision-valid rows; "
            f"fitting a {args.reservoir}-unit echo state network",
            flush=True,
        )
        model = fit(
            runs,
            vehicle,
            size=args.reservoir,
            seed=args.seed,
            holdout=args.holdout,
            vision_sigma_rad=cfg.control.swing_meas_noise_rad,
        )
    except (TrainError, LogError) as exc:
        raise CliError(str(exc)) from exc
    path = save(model, args.out)
    rmse = model.validation_rmse_rad
    print(
        f"wrote {path}: validation RMS angle n/e {rmse[0]:.4f}/{rmse[1]:.4f} rad, physics "
        f"error growth {model.physics_error_rate_rad_s:.4f} rad/s "
        f"(use it with estimate.model: {path})"
    )
    return 0
