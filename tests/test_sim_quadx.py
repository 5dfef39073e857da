"""The rigid-body QUADX flown by the real firmware: motor order and spin as Betaflight's
QUADX mixer drives them (measured on the SITL: roll right raised M3 and M4, pitch forward
M1 and M3, yaw right M2 and M3), hover balance, and the FDM packet's sensor signs."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from loadcam.config import load_config
from loadcam.sim import physics as ph
from loadcam.sim import sitl
from loadcam.sim.quadx import QuadX, euler_from_r, r_from_euler
from loadcam.sim.world import params_from_config

CFG = load_config(None)
PARAMS = params_from_config(CFG)
HOVER_U = sitl.quad_params(CFG).command_for(CFG.control.mass_kg * 9.80665 / 4.0)


def _fly(motors: tuple[float, float, float, float], steps: int = 100) -> QuadX:
    quad = QuadX(sitl.quad_params(CFG))
    quad.thrust[:] = quad.p.thrust_of(HOVER_U)
    state = ph.initial_state(PARAMS, (0.0, 0.0, -5.0), hovering=True)
    for _ in range(steps):
        state, _ = quad.step(state, motors, ph.Inputs(), PARAMS, 0.002)
    return quad


@pytest.mark.parametrize(
    ("raised", "axis", "sign"),
    [
        ((2, 3), 0, +1),
        ((0, 2), 1, -1),
        ((1, 2), 2, +1),
    ],  # M3+M4 roll right, M1+M3 nose down, M2+M3 yaw right
)
def test_motor_pairs_turn_the_body_as_the_mixer_expects(raised, axis, sign) -> None:
    m = [HOVER_U] * 4
    for i in raised:
        m[i] += 0.05
    att = _fly((m[0], m[1], m[2], m[3])).attitude
    assert math.copysign(1.0, att[axis]) == sign and abs(att[axis]) > math.radians(0.5)
    assert all(abs(a) < 1e-6 for i, a in enumerate(att) if i != axis)


def test_hover_command_holds_vehicle_and_load() -> None:
    quad = _fly((HOVER_U,) * 4, steps=500)
    assert float(quad.thrust.sum()) == pytest.approx(CFG.control.mass_kg * 9.80665, rel=1e-3)
    assert np.allclose(quad.specific_force_body, (0.0, 0.0, -9.80665), atol=0.05)
    assert quad.p.thrust_of(quad.p.command_for(2.0)) == pytest.approx(2.0)
    # The controller's hover feedforward maps to that command through Betaflight's
    # throttle range (min_check 1050 .. 2000 onto idle 0.055 .. 1).
    us = sitl.hover_throttle_us(CFG)
    assert 0.055 + (us - 1050) / 950 * 0.945 == pytest.approx(HOVER_U)


def test_fdm_packet_signs() -> None:
    quad = QuadX(sitl.quad_params(CFG))
    quad.r = r_from_euler(0.0, math.radians(-10.0), 0.0)  # nose down 10°
    quad.w = np.array([0.1, 0.2, 0.3])  # body FRD p, q, r
    quad.specific_force_body = quad.r.T @ np.array([0.0, 0.0, -9.80665])
    state = ph.initial_state(PARAMS, (1.0, 2.0, -3.0), hovering=True)
    v = struct.unpack("<18d", sitl.fdm_packet(quad, state, 1.0))
    assert len(sitl.fdm_packet(quad, state, 1.0)) == 144
    assert v[1:4] == pytest.approx((0.1, 0.2, -0.3))  # gyro (p, q, -r)
    g = 9.80665
    s10, c10 = math.sin(math.radians(10)), math.cos(math.radians(10))
    assert v[4:7] == pytest.approx((g * s10, 0.0, -g * c10), abs=1e-6)  # -(specific force, FLU)
    assert v[16] == pytest.approx(3.0) and v[15] > sitl.HOME_LAT_DEG  # alt m; 1 m north
    assert euler_from_r(quad.r)[1] == pytest.approx(math.radians(-10.0))
