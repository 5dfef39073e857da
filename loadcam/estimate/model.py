"""The swing model file: a trained echo state network and the physics predictor's measured
error growth, written by ``loadcam train`` and read by the controller.

Format (``docs/estimate.md``): a numpy ``.npz`` archive (a zip of ``.npy`` arrays, read with
``allow_pickle=False``: a model file cannot run code) holding

* ``meta``: one JSON string: ``format`` = ``"loadcam-swing-model"``, ``version`` (1), what
  the model was trained for (``cable_length_m``, ``rate_hz``, ``max_angle_deg``,
  ``hover_throttle_us``, ``load_mass_kg``, ``mass_kg``, ``accel_filter_s``), ``features`` and ``outputs`` (names,
  in order), the reservoir's ``leak``, ``validation_rmse_rad`` (per output, on held-out runs),
  ``physics_error_rate_rad_s``, ``trained_on`` (log files), ``created_utc``, and ``sha256``:
  the digest of every array below in a fixed order;
* ``w_in``, ``w``, ``z_mean``, ``z_scale``: the reservoir; ``w_out``, ``p``: the readout and
  its RLS inverse correlation; ``input_lo``, ``input_hi``: the training inputs' range.

:func:`load` refuses, with a one-line reason (:class:`ModelError`), a file that is not a
model, is truncated or altered (the zip's CRC, the digest), has another version, other
features or shapes, or was trained for another vehicle (cable length, control rate, stick
scale, the inputs' acceleration filter; load or vehicle mass beyond ``MATCH_TOLERANCE``). The controller then runs without it.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.estimate import esn
from loadcam.estimate.features import FEATURES

FORMAT = "loadcam-swing-model"
VERSION = 1
OUTPUTS: tuple[str, ...] = ("angle_n", "angle_e", "rate_n", "rate_e")
ARRAYS: tuple[str, ...] = ("w_in", "w", "z_mean", "z_scale", "w_out", "p", "input_lo", "input_hi")
MATCH_TOLERANCE = 0.05  # relative difference allowed in cable length and masses
MATCHED = (
    "cable_length_m",
    "rate_hz",
    "max_angle_deg",
    "hover_throttle_us",
    "load_mass_kg",
    "mass_kg",
    "accel_filter_s",
)


class ModelError(ValueError):
    """A model file that cannot be used; the message is the one-line reason."""


@dataclass(frozen=True)
class Vehicle:
    """What a model is trained for (from the config it runs with)."""

    cable_length_m: float
    rate_hz: float
    max_angle_deg: float
    hover_throttle_us: float
    load_mass_kg: float
    mass_kg: float
    accel_filter_s: float = 0.0  # the inputs' acceleration filter (estimate.accel_filter_s)

    @classmethod
    def from_config(cls, cfg: Any) -> Vehicle:
        c = cfg.control
        return cls(
            cfg.load.cable_length_m,
            c.rate_hz,
            c.max_angle_deg,
            c.hover_throttle_us,
            cfg.load.mass_kg,
            c.mass_kg,
            cfg.estimate.accel_filter_s,
        )


@dataclass(frozen=True, eq=False)
class SwingModel:
    reservoir: esn.Reservoir
    readout: esn.Readout
    input_lo: np.ndarray
    input_hi: np.ndarray
    vehicle: Vehicle
    validation_rmse_rad: tuple[float, ...]  # per output, on runs not trained on
    physics_error_rate_rad_s: float
    meta: dict[str, Any] = field(default_factory=dict)  # the rest (trained_on, created_utc)


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in ARRAYS:
        a = np.ascontiguousarray(arrays[name], dtype=np.float64)
        h.update(name.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save(model: SwingModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (``.npz`` added by numpy when missing)."""
    arrays = {
        "w_in": model.reservoir.w_in,
        "w": model.reservoir.w,
        "z_mean": model.reservoir.z_mean,
        "z_scale": model.reservoir.z_scale,
        "w_out": model.readout.w_out,
        "p": model.readout.p,
        "input_lo": model.input_lo,
        "input_hi": model.input_hi,
    }
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
    meta = {
        **model.meta,
        "format": FORMAT,
        "version": VERSION,
        **{k: getattr(model.vehicle, k) for k in MATCHED},
        "features": list(FEATURES),
        "outputs": list(OUTPUTS),
        "leak": model.reservoir.leak,
        "validation_rmse_rad": list(model.validation_rmse_rad),
        "physics_error_rate_rad_s": model.physics_error_rate_rad_s,
        "sha256": _digest(arrays),
    }
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("wb") as f:
        contents: dict[str, Any] = {"meta": np.array(json.dumps(meta, sort_keys=True)), **arrays}
        np.savez(f, **contents)
    return p


def load(path: str | Path, vehicle: Vehicle | None = None) -> SwingModel:
    """Read and check a model file; ``vehicle``: refuse a model trained for another one.
    Raises :class:`ModelError` with the reason."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            names = set(z.files)
            if "meta" not in names:
                raise ModelError(f"{p}: not a {FORMAT} file (no meta)")
            missing = [n for n in ARRAYS if n not in names]
            if missing:
                raise ModelError(f"{p}: missing arrays {', '.join(missing)}")
            meta_text = str(z["meta"])
            arrays = {n: np.asarray(z[n], dtype=np.float64) for n in ARRAYS}
    except ModelError:
        raise
    except FileNotFoundError:
        raise ModelError(f"{p}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise ModelError(f"{p}: not a readable model file ({type(exc).__name__}: {exc})") from None
    try:
        meta = json.loads(meta_text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{p}: meta is not JSON ({exc.msg})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{p}: not a {FORMAT} file (format {meta.get('format')!r})")
    if meta.get("version") != VERSION:
        raise ModelError(
            f"{p}: model version {meta.get('version')!r}, this loadcam reads version {VERSION}"
        )
    if meta.get("sha256") != _digest(arrays):
        raise ModelError(f"{p}: arrays do not match their digest (corrupt or altered)")
    if tuple(meta.get("features", ())) != FEATURES or tuple(meta.get("outputs", ())) != OUTPUTS:
        raise ModelError(
            f"{p}: trained on features {meta.get('features')} -> {meta.get('outputs')}, "
            f"this loadcam uses {list(FEATURES)} -> {list(OUTPUTS)}"
        )
    n_in, n_out = len(FEATURES), len(OUTPUTS)
    size = arrays["w"].shape[0] if arrays["w"].ndim == 2 else -1
    m = 1 + n_in + size
    shapes = {
        "w": (size, size),
        "w_in": (size, 1 + n_in),
        "z_mean": (n_in,),
        "z_scale": (n_in,),
        "w_out": (n_out, m),
        "p": (m, m),
        "input_lo": (n_in,),
        "input_hi": (n_in,),
    }
    for name, shape in shapes.items():
        if arrays[name].shape != shape:
            raise ModelError(f"{p}: {name} has shape {arrays[name].shape}, expected {shape}")
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        raise ModelError(f"{p}: arrays hold NaN or infinity")
    if np.any(arrays["z_scale"] <= 0):
        raise ModelError(f"{p}: z_scale must be > 0")
    try:
        # accel_filter_s joined version 1 later: a file without it was trained unfiltered
        trained = Vehicle(
            **{k: float(meta.get(k, 0.0) if k == "accel_filter_s" else meta[k]) for k in MATCHED}
        )
        leak = float(meta["leak"])
        rmse = tuple(float(v) for v in meta["validation_rmse_rad"])
        rate = float(meta["physics_error_rate_rad_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"{p}: meta lacks or mangles {exc}") from None
    if len(rmse) != n_out or not all(math.isfinite(v) and v >= 0 for v in rmse):
        raise ModelError(f"{p}: validation_rmse_rad must be {n_out} numbers >= 0")
    if not (0.0 < leak <= 1.0) or not (math.isfinite(rate) and rate >= 0):
        raise ModelError(f"{p}: leak {leak} or physics_error_rate_rad_s {rate} out of range")
    if vehicle is not None:
        reason = mismatch(trained, vehicle)
        if reason:
            raise ModelError(f"{p}: trained for another vehicle: {reason}")
    res = esn.Reservoir(arrays["w_in"], arrays["w"], leak, arrays["z_mean"], arrays["z_scale"])
    rest = {k: v for k, v in meta.items() if k in ("trained_on", "created_utc", "esn")}
    return SwingModel(
        res,
        esn.Readout(arrays["w_out"], arrays["p"]),
        arrays["input_lo"],
        arrays["input_hi"],
        trained,
        rmse,
        rate,
        rest,
    )


def mismatch(trained: Vehicle, actual: Vehicle) -> str:
    """Why a model trained for ``trained`` does not fit ``actual`` ("" when it does)."""
    exact = ("rate_hz", "max_angle_deg", "hover_throttle_us", "accel_filter_s")
    for k in MATCHED:
        a, b = getattr(trained, k), getattr(actual, k)
        if k in exact:
            if abs(a - b) > 1e-6 * max(abs(a), 1.0):
                return f"{k} {a:g} (config: {b:g})"
        elif abs(a - b) > MATCH_TOLERANCE * max(abs(b), 1e-9):
            return f"{k} {a:g} (config: {b:g}, more than {MATCH_TOLERANCE:.0%} off)"
    return ""
