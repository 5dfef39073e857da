"""The linear loop model (vehicle + pendulum + FC attitude response + delay), the swing
gains placed on it, and the margins it reports."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from loadcam.config import Config, from_dict
from loadcam.control import margins as mg
from loadcam.control import swing

MU = 0.126 / (0.714 - 0.126)
FIRMWARE = mg.AttitudeModel(17.0, 0.25, 0.035)  # the first SITL profile, identified (control.md)
SIMULATOR = mg.AttitudeModel(15.0, 0.9, 0.0)


@pytest.mark.parametrize("delay", [0.01, 0.035, 0.1])
def test_pade_follows_the_delay_at_loop_frequencies(delay):
    a, b, c, d = mg._pade(delay)
    for w in np.linspace(0.5, 1.5 / delay, 9):
        s = 1j * w
        h = (c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b))[0, 0] + d[0, 0]
        assert abs(h - cmath.exp(-s * delay)) < 0.02


@pytest.mark.parametrize("length", [0.5, 1.0, 2.0, 3.0])
def test_placement_with_an_ideal_attitude_loop_is_the_closed_form(length):
    closed = swing.accel_gains(length, MU, 2.0, 2.5, 0.3)
    ka, kr = mg.place_pendulum(length, MU, 2.0, 2.5, 1e-4, 0.3, mg.AttitudeModel())
    assert ka == pytest.approx(closed.k_angle, rel=0.02)
    assert kr == pytest.approx(closed.k_rate, rel=0.02, abs=0.01)


@pytest.mark.parametrize("length", [0.5, 1.0, 3.0])
@pytest.mark.parametrize("lead", [0.0, 0.1])
def test_the_placed_pole_is_a_closed_loop_pole(length, lead):
    """On the firmware's attitude model with its delay: the pendulum pair sits where it was
    placed (the eigenvalues use a Padé delay, the placement the exact one)."""
    ka, kr = mg.place_pendulum(length, MU, 2.0, 2.5, 0.05, 0.3, FIRMWARE, lead)
    eig = mg.closed_loop(mg.Loop(length, MU, 2.0, 2.5, 0.05, ka, kr, lead, FIRMWARE))
    wp = math.sqrt((1 + MU) * mg.G / length)
    want = complex(-0.3 * wp, wp * math.sqrt(1 - 0.09))
    assert min(abs(e - want) for e in eig) < 0.02 * wp


def test_the_closed_form_design_ignoring_the_attitude_loop_loses_damping_on_the_firmware():
    """The reason for placing on the attitude model: at 0.5 m the closed-form gains, flown
    on the firmware's response, leave a mode less damped, with less delay margin, than
    when placed on it."""
    closed = swing.accel_gains(0.5, MU, 2.0, 2.5, 0.3)
    naive = mg.margins(
        mg.Loop(0.5, MU, 2.0, 2.5, 0.05, closed.k_angle, closed.k_rate, 0.0, FIRMWARE)
    )
    ka, kr = mg.place_pendulum(0.5, MU, 2.0, 2.5, 0.05, 0.3, FIRMWARE)
    placed = mg.margins(mg.Loop(0.5, MU, 2.0, 2.5, 0.05, ka, kr, 0.0, FIRMWARE))
    assert placed.stable
    assert placed.least_damping > naive.least_damping + 0.05
    assert placed.delay_margin_s > 1.3 * naive.delay_margin_s


def test_margins_are_where_the_loop_goes_unstable():
    ka, kr = mg.place_pendulum(1.0, MU, 2.0, 2.5, 0.05, 0.3, FIRMWARE)
    loop = mg.Loop(1.0, MU, 2.0, 2.5, 0.05, ka, kr, 0.0, FIRMWARE)
    m = mg.margins(loop)
    assert m.stable and 1.2 < m.gain_margin < 100 and 0.02 < m.delay_margin_s < 1.0

    def stable(**kw):
        return bool(np.all(mg.closed_loop(loop, **kw).real < 0))

    assert stable(gain=0.97 * m.gain_margin) and not stable(gain=1.03 * m.gain_margin)
    assert stable(extra_delay_s=0.97 * m.delay_margin_s)
    assert not stable(extra_delay_s=1.03 * m.delay_margin_s)


def test_an_unstable_loop_reports_no_margin():
    loop = mg.Loop(1.0, MU, 2.0, 2.5, 0.05, 0.0, -8.0, 0.0, SIMULATOR)  # rate gain fed back
    m = mg.margins(loop)
    assert not m.stable and m.gain_margin == 0.0 and m.delay_margin_s == 0.0


def test_config_places_the_gains_on_the_fc_attitude_model():
    cfg = from_dict(
        Config,
        {
            "control": {
                "fc_attitude_omega_rad_s": 17.0,
                "fc_attitude_damping": 0.25,
                "fc_attitude_delay_s": 0.035,
                "swing_lead_s": 0.0,
            }
        },
    )
    p = swing.SwingParams.from_config(cfg, 1.0)
    c = cfg.control
    mu = swing.mass_ratio(cfg)
    ka, kr = mg.place_pendulum(1.0, mu, c.kp_xy_per_s2, c.kd_xy_per_s, c.d_filter_s, 0.3, FIRMWARE)
    assert (p.k_angle, p.k_rate) == pytest.approx((ka, kr))
    ideal = swing.SwingParams.from_config(from_dict(Config, {}), 1.0)
    assert abs(ideal.k_angle - p.k_angle) > 0.5  # the attitude model changes the design


def test_the_margins_tool_prints_one_row_per_length_and_response(capsys):
    from loadcam.tools import margins as tool

    assert tool.main(["--fc", "24,0.77,0.032", "--fc", "17,0.25,0.035", "--lengths", "0.5,2"]) == 0
    rows = [
        r
        for r in capsys.readouterr().out.splitlines()
        if r.startswith("| 0.5 m") or r.startswith("| 2 m")
    ]
    assert len(rows) == 4 and all("ms |" in r for r in rows)
    slow = mg.AttitudeModel(3.0, 0.3, 0.3)  # far too slow and late for the swing gains
    cfg = from_dict(Config, {})
    assert "unstable" in tool.rows(cfg, {"slow": slow}, [0.5])[-1]
    with pytest.raises(SystemExit, match="W,Z,D"):
        tool.main(["--fc", "fast"])
