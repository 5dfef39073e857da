"""Print the swing-free loop's margins (:mod:`loadcam.control.margins`) for a config: the
accel law's gains as the controller builds them, flown on each attitude response given.

    python -m loadcam.tools.margins --config vehicle.yaml
    python -m loadcam.tools.margins --fc 17,0.25,0.035 --fc 14,0.3,0.05 --lengths 0.5,1,2,3

Each ``--fc W,Z,D`` is an angle-mode response (natural frequency rad/s, damping ratio,
delay s); without one: the simulator's model (``sim.attitude_*``, half a control period
of delay) and the
Betaflight SITL responses measured in docs/control.md. One markdown row per cable length
and response: the least damped mode, the loop-gain margin, the delay margin.
"""

from __future__ import annotations

import argparse
import sys

from loadcam.config import load_config
from loadcam.control import margins as mg
from loadcam.control.swing import SwingParams, mass_ratio

# Betaflight SITL's ANGLE-mode response (docs/control.md): with the quad450 profile
# (angle_p_gain 100, angle_feedforward 0; `loadcam sim --attitude-response`), and with the
# first profile (angle_p_gain 150, angle_feedforward 50), identified from a flight log
FIRMWARE = mg.AttitudeModel(24.0, 0.77, 0.032)
FIRMWARE_FIRST = mg.AttitudeModel(17.0, 0.25, 0.035)


def _model(text: str) -> mg.AttitudeModel:
    try:
        w, z, d = (float(v) for v in text.split(","))
    except ValueError:
        raise SystemExit(f"--fc wants W,Z,D (rad/s, damping, delay s), got {text!r}") from None
    return mg.AttitudeModel(w, z, d)


def rows(cfg, models: dict[str, mg.AttitudeModel], lengths: list[float]) -> list[str]:
    c = cfg.control
    mu = mass_ratio(cfg)
    out = [
        "| L | attitude response | modes below 60 rad/s (rad/s, ζ) | least ζ | gain margin | "
        "delay margin |",
        "|---|---|---|---|---|---|",
    ]
    for length in lengths:
        p = SwingParams.from_config(cfg, length)
        for name, att in models.items():
            loop = mg.Loop(
                length, mu, c.kp_xy_per_s2, c.kd_xy_per_s, c.d_filter_s,
                p.k_angle, p.k_rate, p.lead_s, att,
            )  # fmt: skip
            m = mg.margins(loop)
            if not m.stable:
                out.append(f"| {length:g} m | {name} | unstable | | | |")
                continue
            modes = ", ".join(
                f"{x.omega_rad_s:.1f}/{x.damping:.2f}"
                for x in sorted(m.modes, key=lambda x: x.omega_rad_s)
            )
            gm = "> 100×" if m.gain_margin >= 100 else f"{m.gain_margin:.2f}×"
            out.append(
                f"| {length:g} m | {name} | {modes} | {m.least_damping:.2f} | {gm} "
                f"| {m.delay_margin_s * 1000:.0f} ms |"
            )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m loadcam.tools.margins", description=__doc__)
    ap.add_argument("--config", help="vehicle config (default: built-in)")
    ap.add_argument("--fc", action="append", default=[], help="W,Z,D angle-mode response")
    ap.add_argument("--lengths", default="0.5,1,2,3", help="cable lengths, m")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    if args.fc:
        models = {f"{m.omega_rad_s:g} rad/s, ζ {m.damping:g}, {m.delay_s * 1000:g} ms": m
                  for m in map(_model, args.fc)}  # fmt: skip
    else:
        s = cfg.sim
        models = {
            # the simulator's angle mode, behind half a control period (the RC frame's hold)
            "simulator": mg.AttitudeModel(
                s.attitude_omega_rad_s, s.attitude_damping, 0.5 / cfg.control.rate_hz
            ),
            "Betaflight SITL": FIRMWARE,
            "Betaflight SITL, first profile": FIRMWARE_FIRST,
        }
    lengths = [float(v) for v in args.lengths.split(",")]
    print("\n".join(rows(cfg, models, lengths)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
