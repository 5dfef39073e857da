"""Camera mounting: camera frame -> body frame -> NED (pure math, no cv2).

Frames: camera (OpenCV: x right, y down in the image, z optical axis), body FRD, earth NED.

Default mounting (docs/design.md §2): the camera looks down with the image top towards the nose,
so with a level gimbal ``camera x = body y``, ``camera y = -body x``, ``camera z = body z``.
``camera.rotation_about_axis_deg`` turns the camera about its optical axis from there
(positive = right-handed about camera +z, i.e. image x turning towards image y). The gimbal
sits between body and camera (see :mod:`loadcam.gimbal`)::

    body_from_camera = Rx(gimbal roll) @ Ry(gimbal pitch) @ MOUNT @ Rz(rotation_about_axis)
    ned_from_camera  = ned_from_body(attitude) @ body_from_camera

Gimbal angles: explicit ``gimbal_rad`` (e.g. from frame metadata) always wins; otherwise the
mode decides: ``level`` (-roll, -pitch): only yaw matters; ``fixed`` (0, 0): rigid to the
body; ``servo``: the steady state of the servo model (clamped command).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from loadcam.config import CameraConfig, MountConfig
from loadcam.geometry.rotations import (
    M3,
    V3,
    m3_apply,
    m3_mul,
    m3_ned_from_body,
    m3_rot_x,
    m3_rot_y,
    m3_rot_z,
)
from loadcam.gimbal.servo import gimbal_for_mode
from loadcam.types import Attitude

# Columns: camera x, y, z expressed in body FRD.
BODY_FROM_CAMERA_DEFAULT: M3 = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))


def resolve_gimbal(
    attitude: Attitude, mount_cfg: MountConfig, gimbal_rad: Sequence[float] | None
) -> tuple[float, float]:
    """The gimbal angles to use: ``gimbal_rad`` when given, else the mode's."""
    if gimbal_rad is not None:
        return float(gimbal_rad[0]), float(gimbal_rad[1])
    return gimbal_for_mode(mount_cfg.gimbal, attitude, None, mount_cfg.servo)


def m3_body_from_camera(camera_cfg: CameraConfig, gimbal: tuple[float, float]) -> M3:
    m = BODY_FROM_CAMERA_DEFAULT
    axis = camera_cfg.rotation_about_axis_deg
    if axis != 0.0:
        m = m3_mul(m, m3_rot_z(math.radians(axis)))
    if gimbal[0] != 0.0 or gimbal[1] != 0.0:
        m = m3_mul(m3_mul(m3_rot_x(gimbal[0]), m3_rot_y(gimbal[1])), m)
    return m


def m3_ned_from_camera(
    attitude: Attitude,
    mount_cfg: MountConfig,
    camera_cfg: CameraConfig,
    gimbal_rad: Sequence[float] | None = None,
) -> M3:
    g = resolve_gimbal(attitude, mount_cfg, gimbal_rad)
    nb = m3_ned_from_body(attitude.roll, attitude.pitch, attitude.yaw)
    return m3_mul(nb, m3_body_from_camera(camera_cfg, g))


def camera_position_ned(attitude: Attitude, mount_cfg: MountConfig) -> V3:
    """The camera's position relative to the cable attachment point, NED, m."""
    c = mount_cfg.camera_from_attachment_m
    return m3_apply(
        m3_ned_from_body(attitude.roll, attitude.pitch, attitude.yaw),
        (float(c[0]), float(c[1]), float(c[2])),
    )


def body_from_camera(
    mount_cfg: MountConfig, camera_cfg: CameraConfig, gimbal_rad: Sequence[float] | None
) -> np.ndarray:
    """Camera-frame coordinates to body FRD for gimbal angles ``gimbal_rad`` (camera
    relative to body, rad; None = (0, 0)). ``mount_cfg`` is accepted for symmetry with
    :func:`ned_from_camera`; the mode is not applied here."""
    del mount_cfg
    g = (0.0, 0.0) if gimbal_rad is None else (float(gimbal_rad[0]), float(gimbal_rad[1]))
    return np.array(m3_body_from_camera(camera_cfg, g))


def ned_from_camera(
    attitude: Attitude,
    mount_cfg: MountConfig,
    camera_cfg: CameraConfig,
    gimbal_rad: Sequence[float] | None = None,
) -> np.ndarray:
    """Camera-frame coordinates to NED for the vehicle ``attitude`` and the gimbal (explicit
    ``gimbal_rad``, else from ``mount_cfg.gimbal``)."""
    return np.array(m3_ned_from_camera(attitude, mount_cfg, camera_cfg, gimbal_rad))
