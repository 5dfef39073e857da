"""Replays of ``recorded_frames/``: the goldens (``make golden`` regenerates them), the
estimates against the recordings' truth, and ``loadcam track`` end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from loadcam.bus.topics import decode
from loadcam.render import whole_in_view
from loadcam.tools.update_golden import (
    CLOCK_FIELDS,
    RECORDINGS,
    differences,
    golden_path,
    normalise,
    read_golden,
    recordings,
    replay,
)

FOLDERS = recordings()
pytestmark = pytest.mark.skipif(not FOLDERS, reason="no recordings in recorded_frames/")

# Per recording: (largest median, largest p95) swing error in degrees on frames with the
# whole load in view, smallest recall on frames with >= 70 % of it in view.
BOUNDS = {
    "swing": (0.05, 0.1, 0.99),
    "hard_light": (0.05, 0.15, 0.97),
    "fixed_camera": (0.05, 0.1, 0.99),
}


@pytest.fixture(scope="module")
def replays() -> dict[str, list[dict]]:
    return {f.name: replay(f) for f in FOLDERS}


def test_every_recording_has_a_golden() -> None:
    missing = [f.name for f in FOLDERS if not golden_path(f).is_file()]
    assert not missing, f"no golden for {missing}: run `make golden`"


@pytest.mark.parametrize("folder", FOLDERS, ids=[f.name for f in FOLDERS])
def test_replay_matches_the_golden(folder: Path, replays: dict[str, list[dict]]) -> None:
    diff = differences(replays[folder.name], read_golden(golden_path(folder)))
    assert not diff, "replay differs from the golden (`make golden` if intended): " + "; ".join(
        diff[:5]
    )


def test_differences_sees_a_change() -> None:
    base = [{"seq": 1, "valid": True, "pixel": [1.0, 2.0]}]
    assert differences(base, [{"seq": 1, "valid": True, "pixel": [1.0, 2.00001]}]) == []
    assert differences(base, [{"seq": 1, "valid": True, "pixel": [1.0, 2.01]}]) == [
        "message 0 (seq 1): pixel differ"
    ]
    assert differences(base, [{"seq": 1, "valid": False, "pixel": [1.0, 2.0]}]) != []
    assert differences(base, base + base) != []


def _angle_deg(a: list[float], b: list[float]) -> float:
    va, vb = np.asarray(a), np.asarray(b)
    return math.degrees(
        math.acos(min(1.0, float(va @ vb / (np.linalg.norm(va) * np.linalg.norm(vb)))))
    )


@pytest.mark.parametrize("folder", FOLDERS, ids=[f.name for f in FOLDERS])
def test_replay_agrees_with_the_truth(folder: Path, replays: dict[str, list[dict]]) -> None:
    meta = [
        json.loads(line)
        for line in (folder / "meta.jsonl").read_text().splitlines()
        if line.strip()
    ]
    msgs = replays[folder.name]
    assert [m["seq"] for m in msgs] == [m["seq"] for m in meta]
    errors, in_view, found, empty, false = [], 0, 0, 0, 0
    for m, msg in zip(meta, msgs):
        truth = m["truth"]
        frac = truth.get("visible_fraction", 0.0)
        if frac >= 0.7:
            in_view += 1
            found += msg["valid"]
        if frac == 0.0:
            empty += 1
            false += msg["valid"]
        if whole_in_view(truth) and msg["valid"]:
            errors.append(_angle_deg(msg["load_ned_m"], truth["load_ned_m"]))
            assert math.dist(msg["pixel"], truth["pixel"]) < 1.0
    med_max, p95_max, recall_min = BOUNDS.get(folder.name, (0.2, 0.6, 0.95))
    assert len(errors) >= 0.5 * in_view > 0
    assert np.median(errors) <= med_max and np.percentile(errors, 95) <= p95_max
    assert found / in_view >= recall_min
    assert false == 0 or false / empty <= 0.005


def test_loadcam_track_end_to_end() -> None:
    folder = RECORDINGS / "swing"
    if not folder.is_dir():
        pytest.skip("no recorded_frames/swing")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "loadcam",
            "track",
            "--source",
            f"frames:{folder}",
            "--jsonl",
            "-",
            "--no-bus",
        ],
        capture_output=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr.decode()
    lines = proc.stdout.decode().splitlines()
    golden = read_golden(golden_path(folder))
    assert len(lines) == len(golden)
    for line in lines:
        decode("load", line)  # each line is a valid bus message
    # and its JSON, field for field, is the golden's (the wire format is unchanged)
    raw = [json.loads(line) for line in lines]
    assert all(list(m)[:2] == ["schema", "t_ns"] and m["schema"] == 1 for m in raw)
    got = [
        normalise({k: v for k, v in m.items() if k not in (*CLOCK_FIELDS, "schema")}) for m in raw
    ]
    assert differences(got, golden) == []
    err = proc.stderr.decode()
    assert "track: done: 300 frames" in err and "misses:" in err


def test_loadcam_track_refuses_bad_input() -> None:
    for args, says in (
        (["--source", "frames:/no/such/folder", "--no-bus"], "no such folder"),
        (["--source", "webcam", "--no-bus"], "valid forms"),
        (["--source", "sim", "--max-frames", "0", "--no-bus"], "--max-frames"),
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "loadcam", "track", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2, (args, proc.stderr)
        assert says in proc.stderr and proc.stderr.count("\n") == 1
