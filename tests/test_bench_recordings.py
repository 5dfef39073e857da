"""``loadcam bench`` from an installed package (no checkout): the recordings it replays are
rendered into a cache folder instead of being looked for inside site-packages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from loadcam import benchmarks


def test_the_checkout_recordings_are_used_when_present() -> None:
    root = benchmarks.recordings_root()
    assert root == benchmarks.CHECKOUT_RECORDINGS
    assert benchmarks.recording("swing", root) == root / "swing"


def test_without_a_checkout_they_are_rendered_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(benchmarks, "CHECKOUT_RECORDINGS", tmp_path / "site-packages" / "none")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(benchmarks, "RECORDING_RECIPES", {"swing": ("swing", 4, 1)})
    root = benchmarks.recordings_root()
    assert root == tmp_path / "cache" / "loadcam" / "recorded_frames"
    meta = [json.loads(x) for x in (root / "swing" / "meta.jsonl").read_text().splitlines()]
    assert [m["seq"] for m in meta] == [0, 1, 2, 3]
    assert all((root / "swing" / m["file"]).is_file() for m in meta)
    assert "rendering it into" in capsys.readouterr().err
    mtime = (root / "swing" / "meta.jsonl").stat().st_mtime_ns
    benchmarks.recordings_root()  # the second time: nothing rendered
    assert (root / "swing" / "meta.jsonl").stat().st_mtime_ns == mtime
    assert "rendering" not in capsys.readouterr().err
