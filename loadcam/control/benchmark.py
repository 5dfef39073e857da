"""The controller's speed benchmark, in the ``loadcam bench`` form (``run(quick) -> dict``).

It times :func:`loadcam.control.step.controller_step` (swing-free loiter, pose every step,
a load message every third step, as at 100 Hz with a 30 fps camera) against a baseline
measured in the same run: the bare position law :func:`loadcam.control.laws.step`. The
figures are the ratio and the share of a 250 Hz period one step takes (the machine is
shared, so absolute times are reported but not judged).

    python -m loadcam.control.benchmark [--quick]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from typing import Any

from loadcam.config import Config, from_dict
from loadcam.control import inputs as inp
from loadcam.control import laws
from loadcam.control.step import Inputs, StepConfig, controller_step, initial_state
from loadcam.schema import Mode
from loadcam.types import Attitude


def _time_controller(n: int) -> float:
    cfg = StepConfig.from_config(from_dict(Config, {"control": {"manual_source": "bus"}}))
    st = initial_state(cfg)
    t = 10_000_000_000
    seq = 0
    t0 = time.perf_counter()
    for i in range(n):
        t += 10_000_000
        pose = inp.PoseSample((0.01 * math.sin(i / 50), 0.0, -1.5), (0.0, 0.0, 0.0), 0.0, t)
        load = None
        if i % 3 == 0:
            seq += 1
            load = inp.LoadSample(seq, t - 50_000_000, True, (0.1 * math.sin(i / 30), 0.0, 1.0), t)
        cmds: tuple[inp.Command, ...] = ()
        if i == 0:
            cmds = (inp.ArmRequest(True), inp.ModeRequest(Mode.SWING_FREE_LOITER))
        st, _ = controller_step(
            st, Inputs(pose, load, Attitude(0.01, 0.02, 0.0), None, cmds), cfg, t
        )
    return (time.perf_counter() - t0) / n


def _time_law(n: int) -> float:
    p = laws.ControlParams.from_config(Config().control)
    st = laws.ControlState()
    m = laws.Measured((0.0, 0.0, -1.5), (0.0, 0.0, 0.0), 0.01, 0.02, 0.0)
    target = laws.Target((1.0, 0.0, -1.5))
    t0 = time.perf_counter()
    for _ in range(n):
        st, _c = laws.step(st, target, m, p, 0.01)
    return (time.perf_counter() - t0) / n


def run(quick: bool = False) -> dict[str, Any]:
    n, reps = (500, 3) if quick else (3000, 5)
    _time_controller(200)  # warm up
    ctl, law = [], []
    for r in range(reps):  # interleaved, so a burst of load hits both sides of the ratio
        ctl.append(_time_controller(n))
        law.append(_time_law(n))
        print(f"  control step timing {r + 1}/{reps}", flush=True)
    step_s, law_s = statistics.median(ctl), statistics.median(law)
    out = {
        "controller_step_us": round(step_s * 1e6, 1),
        "position_law_us": round(law_s * 1e6, 1),
        "ratio_to_law": round(step_s / law_s, 2),
        "share_of_250hz_period": round(step_s * 250.0, 4),
        "steps_per_s": round(1.0 / step_s),
    }
    print(
        f"controller_step {out['controller_step_us']} µs = {out['ratio_to_law']}x the bare "
        f"position law ({out['position_law_us']} µs), {100 * out['share_of_250hz_period']:.1f} % "
        f"of a 250 Hz period"
    )
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    run(ap.parse_args().quick)
