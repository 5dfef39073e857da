"""Servo gimbal: level vs fixed vs servo (limits, lag, PWM, residual tilt)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcam.config import Config, MountConfig, ServoGimbalConfig, replace_section
from loadcam.geometry import (
    Rig,
    camera_from_config,
    load_from_pixel,
    ned_from_camera,
    pixel_from_load,
)
from loadcam.gimbal import GimbalState, gimbal_for_mode, pwm_us, servo_limits_rad, step
from loadcam.types import Attitude


def test_modes() -> None:
    att = Attitude(0.2, -0.3, 1.0)
    assert gimbal_for_mode("level", att) == (-0.2, 0.3)
    assert gimbal_for_mode("fixed", att) == (0.0, 0.0)
    assert gimbal_for_mode("servo", att, GimbalState((0.05, 0.01))) == (0.05, 0.01)
    with pytest.raises(ValueError, match="gimbal mode"):
        gimbal_for_mode("wobbly", att)


def test_level_mode_levels_the_camera_exactly() -> None:
    cfg = Config()
    for att in (Attitude(0.3, 0.1, 0.2), Attitude(-0.4, -0.35, -2.0)):
        g = gimbal_for_mode("level", att)
        nc = ned_from_camera(att, cfg.mount, cfg.camera, g)
        np.testing.assert_allclose(nc @ [0, 0, 1], [0, 0, 1], atol=1e-15)  # optical axis down


@pytest.mark.parametrize(
    ("roll_deg", "pitch_deg", "expect_deg"),
    [
        (10.0, -5.0, (-10.0, 5.0)),  # within travel: reversed attitude
        (50.0, 0.0, (-35.0, 0.0)),  # beyond the 35 deg roll travel: clamped
        (0.0, -60.0, (0.0, 35.0)),  # beyond the pitch travel
    ],
)
def test_servo_steady_state_and_limits(
    roll_deg: float, pitch_deg: float, expect_deg: tuple[float, float]
) -> None:
    att = Attitude(math.radians(roll_deg), math.radians(pitch_deg))
    state = GimbalState()
    out = None
    for _ in range(200):  # 2 s at 100 Hz, tau 0.06 s: settled
        state, out = step(state, att, Config().mount.servo, 0.01)
    assert out is not None
    np.testing.assert_allclose(np.degrees(out.gimbal_rad), expect_deg, atol=1e-6)
    # residual tilt = achieved - needed: zero inside the travel, the excess outside it
    need = (-att.roll, -att.pitch)
    np.testing.assert_allclose(
        out.residual_rad, (out.gimbal_rad[0] - need[0], out.gimbal_rad[1] - need[1]), atol=1e-15
    )
    assert gimbal_for_mode("servo", att, None, Config().mount.servo) == pytest.approx(
        out.gimbal_rad, abs=1e-6
    )


def test_first_order_lag() -> None:
    cfg = ServoGimbalConfig(time_constant_s=0.1)
    att = Attitude(roll=0.2)
    _, out = step(GimbalState(), att, cfg, 0.1)  # one time constant
    assert out.gimbal_rad[0] == pytest.approx(-0.2 * (1 - math.exp(-1)), rel=1e-12)
    # many small steps give the same as one big one (exact discretisation)
    s2 = GimbalState()
    for _ in range(10):
        s2, out2 = step(s2, att, cfg, 0.01)
    assert out2.gimbal_rad[0] == pytest.approx(out.gimbal_rad[0], rel=1e-12)
    assert out.residual_rad[0] == pytest.approx(-0.2 * (1 - math.exp(-1)) + 0.2)
    # tau = 0: no lag
    _, out0 = step(GimbalState(), att, ServoGimbalConfig(time_constant_s=0.0), 0.01)
    assert out0.gimbal_rad[0] == -0.2 and out0.residual_rad[0] == 0.0


def test_pwm_mapping_and_clamp() -> None:
    assert pwm_us(0.0, 636.6) == 1500
    assert pwm_us(0.5, 636.6) == round(1500 + 318.3)
    assert pwm_us(-2.0, 636.6) == 1000
    assert pwm_us(2.0, 636.6) == 2000
    # a gain so high that the PWM range, not the travel, limits the angle
    cfg = ServoGimbalConfig(us_per_rad=2000.0)
    lr, _ = servo_limits_rad(cfg)
    assert lr == pytest.approx(0.25)
    _, out = step(GimbalState(), Attitude(roll=-0.5), cfg, 10.0)
    assert out.servo_us[0] == 2000 and out.gimbal_rad[0] == pytest.approx(0.25)
    # PWM follows the command (reversed roll): roll right -> servo below 1500
    _, out = step(GimbalState(), Attitude(roll=0.1, pitch=-0.1), MountConfig().servo, 0.0)
    assert out.servo_us[0] < 1500 < out.servo_us[1]


def test_bad_dt() -> None:
    with pytest.raises(ValueError, match="dt"):
        step(GimbalState(), Attitude(), ServoGimbalConfig(), -0.1)


def test_geometry_uses_the_residual_tilt() -> None:
    # A saturated servo gimbal leaves the camera tilted; the geometry with the achieved
    # angles recovers the load exactly, with the ideal (level) angles it does not.
    cfg = replace_section(Config(), "mount", {"gimbal": "servo"})
    cam = camera_from_config(cfg.camera)
    att = Attitude(roll=math.radians(45))
    achieved = gimbal_for_mode("servo", att, None, cfg.mount.servo)
    assert achieved[0] == pytest.approx(-math.radians(35))
    load = (0.1, 0.2, math.sqrt(1 - 0.05))
    px = pixel_from_load(load, Rig.from_config(cfg, cam), att, achieved)
    assert px is not None
    good = load_from_pixel(px, Rig.from_config(cfg, cam), att, achieved)
    assert good.valid and np.allclose(good.load_ned_m or (), load, atol=1e-9)
    assert (
        load_from_pixel(px, Rig.from_config(cfg, cam), att).load_ned_m == good.load_ned_m
    )  # mode default
    ideal = load_from_pixel(px, Rig.from_config(cfg, cam), att, gimbal_for_mode("level", att))
    assert ideal.valid and not np.allclose(ideal.load_ned_m or (), load, atol=1e-2)
