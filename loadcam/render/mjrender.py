"""The second, independent renderer: MuJoCo's OpenGL rasteriser (shadow maps, specular
light, textured ground), offscreen through EGL (``MUJOCO_GL=egl``, the default here) or
OSMesa, for the same :class:`~loadcam.render.Scene` and the same exact truth as
:func:`loadcam.render.render`.

Nothing of loadcam's own renderer is used for the picture: the world is a MuJoCo model
(a ground plane with MuJoCo's built-in checker texture and random marks, the load sphere,
the rope as a capsule from the attachment point to the top of the load, landing-gear legs
as capsules, ground patches as flat ellipsoids and boxes, coloured objects) lit by a
directional light that casts shadows, seen by a MuJoCo camera. Only the lens and sensor
are shared: MuJoCo renders an ideal pinhole a little wider than the camera; every output
pixel's ray (from the camera model, so OpenCV distortion and ``fov_linear`` count) is
looked up in it (``cv2.remap``); then :func:`loadcam.render.renderer.sensor` adds
vignetting, white balance, exposure, motion blur, noise and JPEG.

Frames: the MuJoCo world is NED turned about north, ``(n, -e, -d)``, with the cable
attachment point at the origin (the ground and what lies on it move by ``-vehicle_ne_m``).
A MuJoCo camera looks along its -z with y up: its axes are OpenCV's (x, -y, -z).

Truth: ``pixel`` from :func:`loadcam.geometry.pixel_from_load`; ``visible_fraction`` = the
share of the load's projected silhouette inside the image times the share of its pixels in
MuJoCo's segmentation image (after the same lens remap) that the rope and the legs leave,
as :func:`loadcam.render.render` counts them; ``cord_hidden_fraction`` the share the rope
alone hides (the segmentation rendered again without it).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, ClassVar

import cv2
import numpy as np

from loadcam.config import CameraConfig, Config
from loadcam.geometry.load import Rig, pixel_from_load
from loadcam.geometry.mount import (
    camera_position_ned,
    m3_ned_from_camera,
    resolve_gimbal,
)
from loadcam.geometry.rotations import m3_ned_from_body
from loadcam.render.renderer import (
    camera_cache,
    load_silhouette_area_px,
    scene_truth,
    sensor,
)
from loadcam.render.scene import Scene

MAX_PATCHES = 8
MAX_OBJECTS = 2
N_LEGS = 4
_FAR = (1000.0, 1000.0, -50.0)  # where unused geoms wait, out of every view
_MJ_FROM_NED = np.diag([1.0, -1.0, -1.0])


class MujocoUnavailable(RuntimeError):
    """MuJoCo or its offscreen OpenGL backend cannot be used here (the message says why)."""


def _import_mujoco() -> Any:
    """MuJoCo, imported on first use (an optional dependency: ``pip install mujoco``) with
    the headless EGL backend unless ``MUJOCO_GL`` says otherwise."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoUnavailable(
            f"the mujoco package is not installed ({exc}); pip install mujoco"
        ) from exc
    return mujoco


def unavailable_reason() -> str | None:
    """None when MuJoCo renders offscreen here, else a one-line reason."""
    try:
        MujocoRenderer.shared(CameraConfig())
    except MujocoUnavailable as exc:
        return str(exc)
    return None


def _xml(width: int, height: int, fovy_deg: float) -> str:
    patches = "".join(
        f'<body name="patch{i}" mocap="true" pos="{_FAR[0]} {_FAR[1]} {_FAR[2]}">'
        f'<geom name="pe{i}" type="ellipsoid" size="0.1 0.1 0.001" material="patch"/>'
        f'<geom name="pa{i}" type="box" size="0.1 0.1 0.001" material="patch"/>'
        f'<geom name="pb{i}" type="box" size="0.1 0.1 0.001" material="patch"/></body>'
        for i in range(MAX_PATCHES)
    )
    objects = "".join(
        f'<body name="obj{i}" mocap="true" pos="{_FAR[0]} {_FAR[1]} {_FAR[2]}">'
        f'<geom name="os{i}" type="sphere" size="0.1" material="object"/>'
        f'<geom name="ob{i}" type="box" size="0.1 0.1 0.1" material="object"/></body>'
        for i in range(MAX_OBJECTS)
    )
    legs = "".join(
        f'<body name="leg{i}" mocap="true" pos="{_FAR[0]} {_FAR[1]} {_FAR[2]}">'
        f'<geom name="leg{i}" type="capsule" size="0.008 0.1" material="leg"/></body>'
        for i in range(N_LEGS)
    )
    grounds = "".join(
        f'<texture name="g{k}" type="2d" builtin="checker" width="512" height="512" '
        f'rgb1="{a}" rgb2="{b}" mark="random" random="0.08" markrgb="{m}"/>'
        f'<material name="ground{k}" texture="g{k}" texrepeat="{r} {r}" texuniform="true" '
        f'specular="0.1" shininess="0.1"/>'
        for k, (a, b, m, r) in enumerate(
            [
                (".42 .47 .36", ".46 .50 .40", ".30 .33 .25", 2.0),
                (".55 .50 .42", ".60 .55 .46", ".40 .37 .30", 1.3),
                (".48 .48 .48", ".52 .52 .52", ".35 .35 .35", 3.1),
            ]
        )
    )
    return f"""
<mujoco model="loadcam">
  <statistic extent="2" center="0 0 -1"/>
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="2048" offsamples="2"/>
    <map znear="0.004" zfar="150" shadowclip="3" shadowscale="0.8" haze="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0 0 0" specular="0 0 0" active="1"/>
  </visual>
  <asset>
    {grounds}
    <material name="load" rgba=".1 .1 .1 1" specular="0.5" shininess="0.6"/>
    <material name="cable" rgba=".2 .2 .2 1" specular="0.1" shininess="0.2"/>
    <material name="leg" rgba=".6 .6 .6 1" specular="0.2" shininess="0.3"/>
    <material name="patch" rgba=".1 .1 .1 1" specular="0" shininess="0"/>
    <material name="object" rgba=".8 .3 .1 1" specular="0.3" shininess="0.5"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="true" pos="0 0 5" dir="0 0 -1"
           diffuse=".7 .7 .7" specular=".6 .6 .6" ambient="0 0 0"/>
    <body name="ground" mocap="true" pos="0 0 -2">
      <geom name="ground" type="plane" size="60 60 0.1" material="ground0"/>
    </body>
    {patches}
    {objects}
    <body name="load" mocap="true" pos="0 0 -1">
      <geom name="load" type="sphere" size="0.05" material="load"/>
    </body>
    <body name="cable" mocap="true" pos="0 0 -0.5">
      <geom name="cable" type="capsule" size="0.0015 0.45" material="cable"/>
    </body>
    {legs}
    <body name="cam" mocap="true" pos="0 0 0.05">
      <camera name="cam" fovy="{fovy_deg:.6f}"/>
    </body>
  </worldbody>
</mujoco>
"""


@dataclass
class _Lens:
    """The remap from the MuJoCo pinhole render to the configured camera."""

    map1: np.ndarray
    map2: np.ndarray
    size: tuple[int, int]  # MuJoCo render (width, height)
    fovy_deg: float


def _lens(cam_cfg: CameraConfig) -> _Lens:
    cc = camera_cache(cam_cfg)
    rays = cc.rays
    tx = float(np.abs(rays[..., 0] / rays[..., 2]).max())
    ty = float(np.abs(rays[..., 1] / rays[..., 2]).max())
    f = 1.0 / max(cc.pix_angle, 1e-9)  # same pixel density at the centre
    rw = 2 * math.ceil(f * tx + 3)
    rh = 2 * math.ceil(f * ty + 3)
    fovy = math.degrees(2.0 * math.atan(0.5 * rh / f))
    mu = (0.5 * rw - 0.5 + f * rays[..., 0] / rays[..., 2]).astype(np.float32)
    mv = (0.5 * rh - 0.5 + f * rays[..., 1] / rays[..., 2]).astype(np.float32)
    m1, m2 = cv2.convertMaps(mu, mv, cv2.CV_16SC2)
    return _Lens(m1, m2, (rw, rh), fovy)


def _quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    q = np.zeros(4)
    _import_mujoco().mju_mat2Quat(q, np.ascontiguousarray(m, dtype=np.float64).reshape(9))
    return q


def _z_to(d: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector ``d``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, d)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


def _rgba(bgr: Any, alpha: float = 1.0) -> np.ndarray:
    return np.array([bgr[2] / 255.0, bgr[1] / 255.0, bgr[0] / 255.0, alpha])


class MujocoRenderer:
    """One MuJoCo model and offscreen context per camera config; :meth:`render` poses it
    for each scene (mocap bodies, sizes, colours, light) and renders."""

    _SHARED: ClassVar[dict[str, MujocoRenderer]] = {}

    @classmethod
    def shared(cls, cam_cfg: CameraConfig) -> MujocoRenderer:
        key = repr(cam_cfg)
        r = cls._SHARED.get(key)
        if r is None:
            r = cls._SHARED[key] = cls(cam_cfg)
        return r

    def __init__(self, cam_cfg: CameraConfig) -> None:
        mujoco = _import_mujoco()
        self._mj = mujoco
        self.lens = _lens(cam_cfg)
        rw, rh = self.lens.size
        try:
            self.model = mujoco.MjModel.from_xml_string(_xml(rw, rh, self.lens.fovy_deg))
            self.data = mujoco.MjData(self.model)
            self.renderer = mujoco.Renderer(self.model, rh, rw)
        except Exception as exc:  # the GL backend raises many kinds; all mean "no GL here"
            backend = os.environ.get("MUJOCO_GL", "")
            raise MujocoUnavailable(
                f"MuJoCo cannot render offscreen with MUJOCO_GL={backend}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        self._id = {
            "geom": lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, n),
            "body": lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, n),
            "mat": lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_MATERIAL, n),
        }
        self._mocap = {
            name: int(self.model.body_mocapid[self._id["body"](name)])
            for name in (
                ["ground", "load", "cable", "cam"]
                + [f"patch{i}" for i in range(MAX_PATCHES)]
                + [f"obj{i}" for i in range(MAX_OBJECTS)]
                + [f"leg{i}" for i in range(N_LEGS)]
            )
        }
        self._ground_mats = [self._id["mat"](f"ground{k}") for k in range(3)]

    # ------------------------------------------------------------------ posing
    def _place(self, body: str, pos: np.ndarray, rot: np.ndarray | None = None) -> None:
        i = self._mocap[body]
        self.data.mocap_pos[i] = pos
        self.data.mocap_quat[i] = (1.0, 0.0, 0.0, 0.0) if rot is None else _quat_from_matrix(rot)

    def _hide(self, body: str) -> None:
        self._place(body, np.array(_FAR))

    def _geom(self, name: str) -> int:
        return int(self._id["geom"](name))

    def _pose(self, scene: Scene, cfg: Config) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        att = scene.attitude
        g = resolve_gimbal(att, cfg.mount, scene.gimbal_rad)
        r_nc = np.array(m3_ned_from_camera(att, cfg.mount, cfg.camera, g))
        cam_ned = np.array(camera_position_ned(att, cfg.mount))
        cam_axes = _MJ_FROM_NED @ r_nc @ np.diag([1.0, -1.0, -1.0])
        self._place("cam", _MJ_FROM_NED @ cam_ned, cam_axes)
        vne = np.array([scene.vehicle_ne_m[0], scene.vehicle_ne_m[1]])
        h = scene.height_above_ground_m

        def world(n: float, e: float, d: float) -> np.ndarray:
            return _MJ_FROM_NED @ np.array([n - vne[0], e - vne[1], d])

        # the ground: its texture moves with the world
        self._place("ground", world(0.0, 0.0, h))
        mat = self._ground_mats[scene.ground_seed % 3]
        m.geom_matid[self._geom("ground")] = mat
        m.mat_rgba[mat] = (min(1.0, scene.ground_gain),) * 3 + (1.0,)
        # the load
        load = np.array(scene.load_ned_m)
        size = scene.load_diameter_m or cfg.load.diameter_m
        self._place("load", _MJ_FROM_NED @ load)
        m.geom_size[self._geom("load")][0] = 0.5 * size
        lm = self._id["mat"]("load")
        m.mat_rgba[lm] = _rgba(scene.load_bgr)
        m.mat_specular[lm] = min(1.0, 0.5 * scene.load_gloss)
        m.mat_shininess[lm] = min(1.0, scene.load_shininess / 128.0)
        # the rope: attachment point to the top of the load
        cg = self._geom("cable")
        if scene.cable:
            dist = float(np.linalg.norm(load))
            top = load * (1.0 - 0.5 * size / dist)
            d = _MJ_FROM_NED @ (top / np.linalg.norm(top))
            half = 0.5 * float(np.linalg.norm(top))
            self._place("cable", _MJ_FROM_NED @ (0.5 * top), _z_to(d))
            dia = scene.cable_diameter_m or cfg.load.cable_diameter_m
            m.geom_size[cg][:2] = (0.5 * dia, half)
            rgb = scene.cable_rgb or tuple(cfg.load.cable_rgb)
            m.mat_rgba[self._id["mat"]("cable")] = (rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, 1)
        else:
            self._hide("cable")
        # legs, body-fixed (the same struts as loadcam's renderer)
        nb = np.array(m3_ned_from_body(att.roll, att.pitch, att.yaw))
        struts = []
        if scene.leg_length_m > 0:
            for x in (0.09, -0.09):
                for y in (0.5 * scene.leg_spread_m, -0.5 * scene.leg_spread_m):
                    struts.append(
                        (
                            nb @ np.array([x, 0.6 * y, -0.02]),
                            nb @ np.array([x, y, scene.leg_length_m]),
                        )
                    )
        m.mat_rgba[self._id["mat"]("leg")] = _rgba(scene.leg_bgr)
        for i in range(N_LEGS):
            if i < len(struts):
                a, b = struts[i]
                axis = _MJ_FROM_NED @ (b - a)
                length = float(np.linalg.norm(axis))
                self._place(f"leg{i}", _MJ_FROM_NED @ (0.5 * (a + b)), _z_to(axis / length))
                m.geom_size[self._geom(f"leg{i}")][1] = 0.5 * length
            else:
                self._hide(f"leg{i}")
        # ground patches: flat ellipsoids (ellipse, blob), boxes (rect), two boxes (cross)
        for i in range(MAX_PATCHES):
            body = f"patch{i}"
            if i >= len(scene.patches):
                self._hide(body)
                continue
            p = scene.patches[i]
            c, s_ = math.cos(p.angle_rad), math.sin(p.angle_rad)
            rot = _MJ_FROM_NED @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            rot = rot @ _MJ_FROM_NED  # a rotation about down, expressed in the MuJoCo world
            self._place(body, world(p.ne_m[0], p.ne_m[1], h - 0.002), rot)
            half = 0.5 * p.size_m
            ids = [self._geom(f"pe{i}"), self._geom(f"pa{i}"), self._geom(f"pb{i}")]
            for gid in ids:
                m.geom_size[gid] = (1e-4, 1e-4, 1e-4)
                m.geom_rgba[gid] = _rgba(p.bgr)
            if p.shape in ("ellipse", "blob"):
                m.geom_size[ids[0]] = (
                    half,
                    half * (p.aspect if p.shape == "ellipse" else 0.8),
                    0.001,
                )
            elif p.shape == "rect":
                m.geom_size[ids[1]] = (half, half * p.aspect, 0.001)
            else:
                m.geom_size[ids[1]] = (half, 0.3 * half, 0.001)
                m.geom_size[ids[2]] = (0.3 * half, half, 0.001)
        for i in range(MAX_OBJECTS):
            body = f"obj{i}"
            if i >= len(scene.objects):
                self._hide(body)
                continue
            ob = scene.objects[i]
            self._place(body, world(*ob.ned_m))
            sph, box = self._geom(f"os{i}"), self._geom(f"ob{i}")
            r = 0.5 * ob.size_m
            m.geom_size[sph][0] = r if ob.shape == "sphere" else 1e-4
            m.geom_size[box] = (r, r, r) if ob.shape == "box" else (1e-4, 1e-4, 1e-4)
            m.mat_rgba[self._id["mat"]("object")] = _rgba(ob.bgr)
        # the sun: a directional light; the shadowed share is the ambient (headlight) light
        light_dir = _MJ_FROM_NED @ -np.array(scene.sun_dir_ned())
        m.light_dir[0] = light_dir
        m.light_pos[0] = -3.0 * light_dir
        diffuse = 1.0 - scene.ambient
        m.light_diffuse[0] = (diffuse, diffuse, diffuse)
        m.vis.headlight.ambient[:] = (scene.ambient,) * 3
        return r_nc, cam_ned

    # ------------------------------------------------------------------ render
    def _segmentation(self) -> np.ndarray:
        """The geom ids of the posed scene's pixels (segmentation rendering on)."""
        self._mj.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera="cam")
        return np.asarray(self.renderer.render()[..., 0]).copy()

    def render(self, scene: Scene, cfg: Config) -> tuple[np.ndarray, dict[str, Any]]:
        mj = self._mj
        r_nc, cam_ned = self._pose(scene, cfg)
        mj.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera="cam")
        rgb = self.renderer.render()
        # Visibility: the load's pixels as drawn (rope and legs over it), with the rope out
        # of the way, and with the legs gone too (the whole load within the image).
        self.renderer.enable_segmentation_rendering()
        seg = self._segmentation()
        seg_uncorded = seg
        if scene.cable:
            self._hide("cable")
            seg_uncorded = self._segmentation()
        seg_alone = seg_uncorded
        if scene.leg_length_m > 0:
            for i in range(N_LEGS):
                self._hide(f"leg{i}")
            seg_alone = self._segmentation()
        self.renderer.disable_segmentation_rendering()
        lens = self.lens
        img = cv2.remap(
            np.ascontiguousarray(rgb[..., ::-1]),
            lens.map1,
            lens.map2,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        load_id = self._geom("load")

        def load_pixels(seg_img: np.ndarray) -> float:
            mask = (seg_img == load_id).astype(np.uint8) * 255
            return float(cv2.countNonZero(cv2.remap(mask, lens.map1, lens.map2, cv2.INTER_NEAREST)))

        vis, alone = load_pixels(seg), load_pixels(seg_alone)
        uncorded = load_pixels(seg_uncorded) if seg_uncorded is not seg else vis
        cc = camera_cache(cfg.camera)
        img = sensor(img, scene, cc)
        att = scene.attitude
        g = resolve_gimbal(att, cfg.mount, scene.gimbal_rad)
        px = pixel_from_load(scene.load_ned_m, Rig.from_config(cfg, cc.model), att, g)
        centre_cam = (np.array(scene.load_ned_m) - cam_ned) @ r_nc
        size = scene.load_diameter_m or cfg.load.diameter_m
        area, inside = load_silhouette_area_px(cc, centre_cam, size, clip=True)
        fraction = cord_hidden = 0.0
        if area > 0 and alone > 0 and px is not None:
            in_image = min(1.0, inside / area)
            fraction = in_image * min(1.0, vis / alone)
            cord_hidden = max(0.0, in_image * min(1.0, uncorded / alone) - fraction)
        return img, scene_truth(scene, px, fraction, cord_hidden)


def render_mujoco(scene: Scene, cfg: Config) -> tuple[np.ndarray, dict[str, Any]]:
    """:func:`loadcam.render.render`'s twin through MuJoCo; raises
    :class:`MujocoUnavailable` when it cannot render here."""
    return MujocoRenderer.shared(cfg.camera).render(scene, cfg)
