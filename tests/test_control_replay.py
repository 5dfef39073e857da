"""The controller's replay golden: a recording of what the control loop read (bus messages,
the FC's MSP replies) in, the same RC frames out (``make golden`` rewrites it; see
loadcam/tools/control_golden.py)."""

from __future__ import annotations

import io

from loadcam.config import Config
from loadcam.control import recording
from loadcam.tools.control_golden import GOLDEN


def test_the_recorded_inputs_give_the_same_rc_frames():
    ticks = recording.read(GOLDEN.read_text().splitlines())
    assert len(ticks) > 500
    modes = {m["mode"] for t in ticks for _rx, m in t["commands"].get("control/mode", [])}
    assert modes, "the recording has no mode command: it would not exercise much"
    got = recording.replay(Config(), ticks)
    for i, (tick, rc) in enumerate(zip(ticks, got, strict=True)):
        assert rc == tick["rc"], (
            f"tick {i} (t_ns {tick['t_ns']}): sent {rc}, the golden has {tick['rc']}; "
            "if the controller changed on purpose: make golden"
        )
    armed = [t for t in ticks if t["rc"][4] > 1500]
    assert armed and max(t["rc"][3] for t in armed) > 1300  # it flew: arm on, throttle up


def test_a_replay_records_the_same_lines():
    """Recording the replayed loop reproduces the recording (the format is complete)."""
    ticks = recording.read(GOLDEN.read_text().splitlines())[:300]
    out = io.StringIO()
    inputs, fc = recording.ReplayInputs(), recording.ReplayFc()
    rec = recording.Recorder(inputs, fc, out)
    recording.replay(Config(), ticks, inputs=inputs, fc=fc, recorder=rec)
    again = recording.read(out.getvalue().splitlines())
    assert again == ticks
