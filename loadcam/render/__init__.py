"""Synthetic scenes in correct perspective with ground truth (cv2 is allowed here)."""

from loadcam.render.renderer import camera_cache, render, whole_in_view
from loadcam.render.scene import (
    GroundPatch,
    Scene,
    SceneObject,
    load_equivalent_ground_m,
    patch_with_area,
    random_patches,
    random_scene,
)

__all__ = [
    "GroundPatch",
    "Scene",
    "SceneObject",
    "camera_cache",
    "load_equivalent_ground_m",
    "patch_with_area",
    "random_patches",
    "random_scene",
    "render",
    "whole_in_view",
]
