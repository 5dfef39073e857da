"""``python -m loadcam.tools.sim_golden``: rewrite tests/golden/sim_fast.json, the figures of
seeded ``sim --fast`` runs (model vision, default config). ``make golden`` runs it; rewrite
it when you change the controller, the simulator or their defaults on purpose, and say so
in the commit (the test compares with a tight tolerance)."""

from __future__ import annotations

import dataclasses
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from loadcam.config import Config
from loadcam.sim import scenarios
from loadcam.sim.fast import run_fast
from loadcam.sim.runner import StatusLine

GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden" / "sim_fast.json"
# scenario -> (settle_s, after_s): short, but long enough for the residual swing (5 s after)
RUNS: dict[str, tuple[float, float]] = {
    "step": (1.0, 6.0),
    "step_no_swing_free": (1.0, 6.0),
}


def figures(cfg: Config | None = None) -> dict[str, dict[str, Any]]:
    """The numeric figures of every run in :data:`RUNS`."""
    cfg = cfg or Config()
    out: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (settle, after) in RUNS.items():
            sc = dataclasses.replace(scenarios.get(name), settle_s=settle, after_s=after)
            got = run_fast(
                cfg, sc, Path(tmp) / name, vision="model", status=StatusLine(io.StringIO())
            )
            out[name] = {
                k: v
                for k, v in got.items()
                if isinstance(v, int | float) and not isinstance(v, bool)
            }
    return out


def main() -> int:
    figs = figures()
    GOLDEN.write_text(json.dumps(figs, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote the figures of {len(figs)} runs to {GOLDEN}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
