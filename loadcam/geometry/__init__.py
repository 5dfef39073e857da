"""Geometry: rotations, camera models, mounting and pixel <-> load vector (no cv2 here).

Frames (docs/design.md §2): NED earth, FRD body, OpenCV camera (x right, y down, z optical axis).
Camera calibration from chessboard images needs OpenCV, so it is :mod:`loadcam.detect.calibrate`.
"""

from loadcam.geometry.camera import (
    CameraModel,
    FovLinearCamera,
    PinholeCamera,
    camera_from_config,
)
from loadcam.geometry.load import (
    LoadEstimate,
    Rig,
    cord_pixels,
    expected_radius_px,
    load_from_pixel,
    load_from_swing,
    load_in_camera,
    pixel_from_load,
    silhouette_rays,
    swing_from_load,
    thesis_load_from_pixel,
)
from loadcam.geometry.mount import (
    BODY_FROM_CAMERA_DEFAULT,
    body_from_camera,
    camera_position_ned,
    ned_from_camera,
    resolve_gimbal,
)
from loadcam.geometry.rotations import ned_from_body, rot_x, rot_y, rot_z

__all__ = [
    "BODY_FROM_CAMERA_DEFAULT",
    "CameraModel",
    "FovLinearCamera",
    "LoadEstimate",
    "PinholeCamera",
    "Rig",
    "body_from_camera",
    "camera_from_config",
    "camera_position_ned",
    "cord_pixels",
    "expected_radius_px",
    "load_from_pixel",
    "load_from_swing",
    "load_in_camera",
    "ned_from_body",
    "ned_from_camera",
    "pixel_from_load",
    "resolve_gimbal",
    "rot_x",
    "rot_y",
    "rot_z",
    "silhouette_rays",
    "swing_from_load",
    "thesis_load_from_pixel",
]
