"""``python -m loadcam.tools.control_golden``: rewrite tests/golden/control_replay.jsonl, a
recording of what the control loop read and sent in a seeded ``sim --fast`` step (model
vision, 1 s settle, 5 s after). ``make golden`` runs it; regenerate when you change the
controller on purpose and say so in the commit."""

from __future__ import annotations

import dataclasses
import io
import sys
import tempfile
from pathlib import Path

from loadcam.config import Config
from loadcam.sim import scenarios
from loadcam.sim.fast import run_fast
from loadcam.sim.runner import StatusLine

GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden" / "control_replay.jsonl"
SCENARIO = "step"


def golden_scenario() -> scenarios.Scenario:
    return dataclasses.replace(scenarios.get(SCENARIO), settle_s=1.0, after_s=5.0)


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp, GOLDEN.open("w", encoding="utf-8") as out:
        run_fast(
            Config(),
            golden_scenario(),
            Path(tmp),
            vision="model",
            status=StatusLine(io.StringIO()),
            record=out,
        )
    n = sum(1 for _ in GOLDEN.open(encoding="utf-8"))
    print(f"wrote {n} control ticks to {GOLDEN}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
