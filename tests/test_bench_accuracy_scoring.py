"""How ``loadcam bench accuracy`` scores one frame: recall counts the load itself, not a
look-alike taken instead (a valid estimate more than ``RIGHT_DEG`` off the truth)."""

from __future__ import annotations

import math

from loadcam.benchmarks.accuracy import RIGHT_DEG, WRONG_TARGET, Tally, _score, variation_set
from loadcam.geometry import load_from_swing
from loadcam.schema import Load

CABLE_M = 1.0
TRUE_SWING = (math.radians(10.0), math.radians(-5.0))


def _load(valid: bool, swing: tuple[float, float] | None, reason: str = "ok") -> Load:
    ned = None
    if swing is not None:
        n, e, d = (float(v) for v in load_from_swing(swing, CABLE_M))
        ned = (n, e, d)
    return Load(
        seq=0,
        t_capture_ns=0,
        valid=valid,
        pixel=(320.0, 240.0) if valid else None,
        area_px=100.0 if valid else 0.0,
        load_ned_m=ned,
        swing_rad=swing,
        latency_ms=1.0,
        reason=reason,
    )


def _scored(msg: Load, fraction: float) -> Tally:
    tally = Tally()
    truth = {"visible_fraction": fraction, "visible": fraction > 0}
    _score(tally, msg, truth, load_from_swing(TRUE_SWING, CABLE_M), "pinhole")
    return tally


def test_the_load_itself_is_recalled() -> None:
    near = (TRUE_SWING[0] + math.radians(0.2), TRUE_SWING[1])
    tally = _scored(_load(True, near), 1.0)
    assert (tally.in_view, tally.recalled, tally.misses) == (1, 1, {})


def test_a_look_alike_taken_with_the_load_in_view_is_a_miss() -> None:
    off = (TRUE_SWING[0] + math.radians(3.0 * RIGHT_DEG), TRUE_SWING[1])
    tally = _scored(_load(True, off), 0.9)
    assert (tally.in_view, tally.recalled) == (1, 0)
    assert tally.misses == {WRONG_TARGET: 1}
    assert tally.summary()["recall"] == 0.0


def test_a_miss_keeps_its_reason_and_an_estimate_without_the_load_is_false() -> None:
    tally = _scored(_load(False, None, reason="bad_shape"), 1.0)
    assert tally.misses == {"bad_shape": 1}
    empty = _scored(_load(True, TRUE_SWING), 0.0)
    assert (empty.empty, empty.false, empty.in_view) == (1, 1, 0)


def test_the_variation_set_reports_the_centre_error_of_each_variation() -> None:
    """Issue 10: the cord and the highlight must not pull the centre by more than 0.3 px.
    ``variation_set`` reports |pixel - true pixel| of the loads found wholly in view, per
    variation; on 40 of our renderer's scenes (tuning seed 7) every cord colour and
    highlight keeps the median within that."""
    out = variation_set(40, "loadcam", seed=7)
    overall = out["centre_error_px"]
    assert overall["n"] >= 10  # 14: the rest cut by the edge or under a leg
    by = out["centre_error_px_by_variation"]
    for var in ("cord", "highlight"):
        assert sum(x["n"] for x in by[var].values()) == overall["n"]  # each scene once
        for value, x in by[var].items():
            assert x["n"] > 0 and x["median_px"] is not None, (var, value)
            assert x["median_px"] <= 0.3, (var, value, x)
            assert x["p95_px"] >= x["median_px"]
