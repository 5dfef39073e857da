"""Rotation matrices (pure numpy / plain math, no cv2).

Frames (docs/design.md §2): earth NED (x north, y east, z down), body FRD (x forward, y right,
z down). Attitude is ZYX Euler in rad, pitch positive nose UP::

    ned_from_body = Rz(yaw) @ Ry(pitch) @ Rx(roll)

A matrix named ``a_from_b`` maps a vector's coordinates in frame ``b`` to frame ``a``.

The ``m3_*`` helpers work on 3x3 matrices as tuples of row tuples in plain Python floats;
the per-frame geometry path uses them because numpy's per-call overhead on 3x3 arrays is
larger than the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from loadcam.types import Attitude

M3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
V3 = tuple[float, float, float]

IDENTITY: M3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def m3_rot_x(a: float) -> M3:
    c, s = math.cos(a), math.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def m3_rot_y(a: float) -> M3:
    c, s = math.cos(a), math.sin(a)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def m3_rot_z(a: float) -> M3:
    c, s = math.cos(a), math.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def m3_mul(a: M3, b: M3) -> M3:
    """The matrix product ``a @ b``."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return (
        (
            a00 * b00 + a01 * b10 + a02 * b20,
            a00 * b01 + a01 * b11 + a02 * b21,
            a00 * b02 + a01 * b12 + a02 * b22,
        ),
        (
            a10 * b00 + a11 * b10 + a12 * b20,
            a10 * b01 + a11 * b11 + a12 * b21,
            a10 * b02 + a11 * b12 + a12 * b22,
        ),
        (
            a20 * b00 + a21 * b10 + a22 * b20,
            a20 * b01 + a21 * b11 + a22 * b21,
            a20 * b02 + a21 * b12 + a22 * b22,
        ),
    )


def m3_apply(m: M3, v: V3) -> V3:
    """``m @ v``."""
    x, y, z = v
    return (
        m[0][0] * x + m[0][1] * y + m[0][2] * z,
        m[1][0] * x + m[1][1] * y + m[1][2] * z,
        m[2][0] * x + m[2][1] * y + m[2][2] * z,
    )


def m3_apply_t(m: M3, v: V3) -> V3:
    """``m.T @ v`` (the inverse of a rotation)."""
    x, y, z = v
    return (
        m[0][0] * x + m[1][0] * y + m[2][0] * z,
        m[0][1] * x + m[1][1] * y + m[2][1] * z,
        m[0][2] * x + m[1][2] * y + m[2][2] * z,
    )


def m3_ned_from_body(roll: float, pitch: float, yaw: float) -> M3:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` written out (the usual aerospace DCM)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def rot_x(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about x (right-handed)."""
    return np.array(m3_rot_x(a))


def rot_y(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about y (right-handed)."""
    return np.array(m3_rot_y(a))


def rot_z(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about z (right-handed)."""
    return np.array(m3_rot_z(a))


def ned_from_body(att: Attitude) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)``: body FRD coordinates to NED."""
    return np.array(m3_ned_from_body(att.roll, att.pitch, att.yaw))
