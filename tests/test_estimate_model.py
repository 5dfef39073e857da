"""The swing model file: round trip, and every way a file can be refused with a one-line
reason (the controller then runs without it)."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from loadcam.config import Config, from_dict
from loadcam.control.step import Inputs, StepConfig, controller_step, initial_state
from loadcam.estimate import esn, model
from loadcam.estimate import features as ft
from loadcam.estimate.model import ModelError, SwingModel, Vehicle

VEHICLE = Vehicle.from_config(Config())


def tiny_model(size: int = 12, rmse: float = 0.03, rate: float = 0.01) -> SwingModel:
    n = len(ft.FEATURES)
    res = esn.make_reservoir(
        n,
        size,
        rho=0.9,
        leak=0.3,
        input_scale=0.5,
        density=0.3,
        seed=2,
        z_mean=np.zeros(n),
        z_scale=np.ones(n),
    )
    rng = np.random.default_rng(1)
    s = rng.normal(size=(200, 1 + n + size))
    ro = esn.fit_ridge(s, rng.normal(size=(200, len(model.OUTPUTS))), 1.0)
    return SwingModel(
        res,
        ro,
        -np.ones(n),
        np.ones(n),
        VEHICLE,
        (rmse, rmse, 0.2, 0.2),
        rate,
        {"trained_on": ["a"], "created_utc": "2026-12-16T00:00:00Z"},
    )


def test_round_trip(tmp_path: Path) -> None:
    m = tiny_model()
    path = model.save(m, tmp_path / "m.npz")
    back = model.load(path, VEHICLE)
    assert back.reservoir.w == pytest.approx(m.reservoir.w)
    assert back.readout.w_out == pytest.approx(m.readout.w_out)
    assert back.readout.p == pytest.approx(m.readout.p)
    assert back.validation_rmse_rad == m.validation_rmse_rad
    assert back.physics_error_rate_rad_s == m.physics_error_rate_rad_s
    assert back.reservoir.leak == m.reservoir.leak
    assert back.meta["trained_on"] == ["a"]


def _rewrite(path: Path, out: Path, *, meta=None, arrays=None) -> Path:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    if meta is not None:
        m = json.loads(str(data["meta"]))
        meta(m)
        data["meta"] = np.array(json.dumps(m))
    if arrays is not None:
        arrays(data)
    with out.open("wb") as f:
        np.savez(f, **data)
    return out


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _bump_version(m):
    m["version"] = 2


def _other_features(m):
    m["features"] = m["features"][:-1]


def _drop_leak(m):
    del m["leak"]


def _alter_weight(d):
    d["w_out"] = d["w_out"] + 1e-3


def _nan_weight(d):
    w = d["w_out"].copy()
    w[0, 0] = np.nan
    d["w_out"] = w


def _drop_array(d):
    del d["p"]


@pytest.mark.parametrize(
    "make, reason",
    [
        (lambda p, t: t / "missing.npz", "no such file"),
        (lambda p, t: _write(t / "x.npz", b"hello"), "not a readable model"),
        (lambda p, t: _write(t / "e.npz", b""), "not a readable model"),
        (
            lambda p, t: _write(t / "h.npz", p.read_bytes()[:200]),
            "not a readable",
        ),
        (lambda p, t: _rewrite(p, t / "v.npz", meta=_bump_version), "version 2"),
        (lambda p, t: _rewrite(p, t / "f.npz", meta=_other_features), "trained on features"),
        (lambda p, t: _rewrite(p, t / "l.npz", meta=_drop_leak), "digest|lacks"),
        (lambda p, t: _rewrite(p, t / "w.npz", arrays=_alter_weight), "digest"),
        (lambda p, t: _rewrite(p, t / "n.npz", arrays=_nan_weight), "digest|NaN"),
        (lambda p, t: _rewrite(p, t / "a.npz", arrays=_drop_array), "missing arrays p"),
    ],
)
def test_a_bad_file_is_refused_with_a_one_line_reason(tmp_path: Path, make, reason) -> None:
    good = model.save(tiny_model(), tmp_path / "good.npz")
    bad = make(good, tmp_path)
    with pytest.raises(ModelError, match=reason) as info:
        model.load(bad, VEHICLE)
    assert "\n" not in str(info.value) and str(bad) in str(info.value)


def test_a_flipped_byte_inside_the_file_is_refused(tmp_path: Path) -> None:
    good = model.save(tiny_model(), tmp_path / "good.npz")
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        info = z.getinfo("w_out.npy")
    # a byte of w_out's data (past its local header and the .npy header)
    data[info.header_offset + 30 + len(info.filename) + 128 + 40] ^= 0x55
    bad = tmp_path / "flipped.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ModelError, match=r"not a readable model|digest"):
        model.load(bad, VEHICLE)


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"cable_length_m": 2.0}, "cable_length_m 1 \\(config: 2"),
        ({"rate_hz": 250.0}, "rate_hz"),
        ({"load_mass_kg": 0.3}, "load_mass_kg"),
        ({"max_angle_deg": 45.0}, "max_angle_deg"),
        ({"accel_filter_s": 0.05}, "accel_filter_s"),
    ],
)
def test_a_model_for_another_vehicle_is_refused(tmp_path: Path, change, reason) -> None:
    path = model.save(tiny_model(), tmp_path / "m.npz")
    with pytest.raises(ModelError, match="trained for another vehicle: " + reason):
        model.load(path, replace(VEHICLE, **change))
    assert model.load(path, replace(VEHICLE, cable_length_m=1.02))  # within 5 %


def test_the_controller_runs_without_a_refused_model(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not really")
    cfg = StepConfig.from_config(from_dict(Config, {"estimate": {"model": str(bad)}}))
    assert cfg.estimate is not None and cfg.estimate.model is None
    assert "not a readable model" in cfg.estimate.model_error
    assert "model refused" in cfg.estimate.describe()
    assert cfg.estimate.physics  # the physics predictor needs no file
    st = initial_state(cfg)
    for k in range(10):
        st, out = controller_step(st, Inputs(), cfg, 10**10 + k * 10**7)
    assert out.swing_source == "none"

    good = model.save(tiny_model(), tmp_path / "good.npz")
    cfg = StepConfig.from_config(from_dict(Config, {"estimate": {"model": str(good)}}))
    assert cfg.estimate is not None and cfg.estimate.model is not None
    assert cfg.estimate.model_error == ""
    assert "echo state network (12 units" in cfg.estimate.describe()
