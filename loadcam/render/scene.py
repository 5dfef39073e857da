"""What a synthetic frame shows: :class:`Scene` and its parts, and :func:`random_scene`.

Positions are NED, m. ``load_ned_m`` is the vector from the cable attachment point (the
vehicle) to the load centre. Ground patches and objects are placed in the world frame whose
origin is where ``vehicle_ne_m`` is measured from, so a moving vehicle flies over them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from loadcam.config import Config
from loadcam.gimbal.servo import gimbal_for_mode
from loadcam.types import Attitude

BGR = tuple[int, int, int]
PATCH_SHAPES = ("ellipse", "rect", "blob", "cross")
OBJECT_SHAPES = ("sphere", "box")


def _check_bgr(name: str, c: BGR) -> None:
    if len(c) != 3 or not all(isinstance(v, int) and 0 <= v <= 255 for v in c):
        raise ValueError(f"{name} must be three ints 0..255 (B, G, R), got {c!r}")


@dataclass(frozen=True)
class GroundPatch:
    """A flat coloured patch on the ground (a dark stain, a mat, a manhole...): centre in
    world NE, m; size across its long axis, m; ``aspect`` = short / long; rotation about down."""

    ne_m: tuple[float, float]
    size_m: float
    shape: str = "ellipse"
    aspect: float = 1.0
    angle_rad: float = 0.0
    bgr: BGR = (30, 30, 30)
    seed: int = 0  # the outline of a "blob"

    def __post_init__(self) -> None:
        if self.shape not in PATCH_SHAPES:
            raise ValueError(f"patch shape must be one of {PATCH_SHAPES}, got {self.shape!r}")
        if not (self.size_m > 0 and 0 < self.aspect <= 1):
            raise ValueError(f"patch size_m must be > 0 and aspect in (0, 1], got {self!r}")
        _check_bgr("patch bgr", self.bgr)


@dataclass(frozen=True)
class SceneObject:
    """A solid object other than the load (a ball, a box): centre in world NED, m
    (``d`` = depth below the attachment point's altitude), size across, m."""

    ned_m: tuple[float, float, float]
    size_m: float
    shape: str = "sphere"
    bgr: BGR = (40, 40, 200)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.shape not in OBJECT_SHAPES:
            raise ValueError(f"object shape must be one of {OBJECT_SHAPES}, got {self.shape!r}")
        if not self.size_m > 0:
            raise ValueError(f"object size_m must be > 0, got {self.size_m}")
        _check_bgr("object bgr", self.bgr)


@dataclass(frozen=True)
class Scene:
    """One synthetic frame's world and imaging conditions.

    ``gimbal_rad`` None means "what ``mount.gimbal`` gives for ``attitude``". The load's
    size comes from ``load.diameter_m`` unless ``load_diameter_m`` is set. Lighting: the sun
    at ``sun_elevation_deg`` above the horizon, ``sun_azimuth_deg`` clockwise from north;
    ``ambient`` is the share of light in shadow (1 = no shadows at all). ``exposure_gain``
    scales the whole image. Imaging: Gaussian ``noise_sigma`` (grey levels), motion blur of
    ``blur_px`` pixels along ``blur_angle_rad`` (image x towards image y), JPEG round trip at
    ``jpeg_quality`` (None = none).

    Realism (issue 10): the ``cable`` from the attachment point to the top of the load with
    its true width and colour (``cable_rgb``/``cable_diameter_m``, else the config's);
    ``load_gloss``/``load_shininess``: Blinn-Phong specular highlight on the load;
    ``leg_length_m`` > 0: body-fixed landing-gear legs (``leg_bgr``) that hide the load at
    large swing; ``vignette`` (corner fall-off), ``wb_gain_bgr`` (white-balance cast);
    ``rate_cam_rad_s`` (camera angular rate, replaces ``blur_px``) blurs over
    ``exposure_s``. Lens distortion comes from the camera config (``dist_coeffs``).
    """

    attitude: Attitude = field(default_factory=Attitude)
    gimbal_rad: tuple[float, float] | None = None
    load_ned_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    height_above_ground_m: float = 1.8
    vehicle_ne_m: tuple[float, float] = (0.0, 0.0)
    ground_seed: int = 0
    sun_elevation_deg: float = 60.0
    sun_azimuth_deg: float = 135.0
    ambient: float = 0.6
    exposure_gain: float = 1.0
    shadows: bool = True
    patches: tuple[GroundPatch, ...] = ()
    objects: tuple[SceneObject, ...] = ()
    noise_sigma: float = 0.0
    noise_seed: int = 0
    blur_px: float = 0.0
    blur_angle_rad: float = 0.0
    jpeg_quality: int | None = None
    load_bgr: BGR = (28, 26, 24)
    load_shape: str = "sphere"
    load_diameter_m: float | None = None
    load_yaw_rad: float = 0.0
    cable: bool = False
    cable_rgb: tuple[int, int, int] | None = None  # None: load.cable_rgb (R, G, B)
    cable_diameter_m: float | None = None  # None: load.cable_diameter_m
    load_gloss: float = 0.0
    load_shininess: float = 40.0
    leg_length_m: float = 0.0  # 0: no landing gear in view
    leg_spread_m: float = 0.30
    leg_bgr: BGR = (150, 150, 150)
    vignette: float = 0.0
    wb_gain_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rate_cam_rad_s: tuple[float, float, float] | None = None
    exposure_s: float = 0.01
    ground_gain: float = 1.0  # the ground's albedo relative to its texture (a dark ground < 1)

    def __post_init__(self) -> None:
        vals = [*self.load_ned_m, self.height_above_ground_m, self.exposure_gain, self.ambient]
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"scene values must be finite, got {vals!r}")
        if self.height_above_ground_m <= 0:
            raise ValueError(f"height_above_ground_m must be > 0, got {self.height_above_ground_m}")
        if self.load_ned_m[2] >= self.height_above_ground_m:
            raise ValueError(
                f"the load ({self.load_ned_m[2]:.2f} m down) must be above the ground "
                f"({self.height_above_ground_m:.2f} m down)"
            )
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"ambient must be in 0..1, got {self.ambient}")
        if not 0.0 < self.exposure_gain <= 10.0:
            raise ValueError(f"exposure_gain must be in (0, 10], got {self.exposure_gain}")
        if not -90.0 <= self.sun_elevation_deg <= 90.0:
            raise ValueError(f"sun_elevation_deg must be in -90..90, got {self.sun_elevation_deg}")
        if self.noise_sigma < 0 or self.blur_px < 0:
            raise ValueError(
                f"noise_sigma and blur_px must be >= 0, got {self.noise_sigma}, {self.blur_px}"
            )
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be None or 1..100, got {self.jpeg_quality}")
        if self.load_shape not in OBJECT_SHAPES:
            raise ValueError(f"load_shape must be one of {OBJECT_SHAPES}, got {self.load_shape!r}")
        _check_bgr("load_bgr", self.load_bgr)
        _check_bgr("leg_bgr", self.leg_bgr)
        if not (0.0 <= self.load_gloss <= 4.0 and self.load_shininess >= 1.0):
            raise ValueError(
                f"load_gloss must be in 0..4 and load_shininess >= 1, got "
                f"{self.load_gloss}, {self.load_shininess}"
            )
        if not 0.0 <= self.vignette < 1.0:
            raise ValueError(f"vignette must be in [0, 1), got {self.vignette}")
        if not 0.0 < self.ground_gain <= 2.0:
            raise ValueError(f"ground_gain must be in (0, 2], got {self.ground_gain}")
        if not all(0.0 < g <= 4.0 for g in self.wb_gain_bgr):
            raise ValueError(f"wb_gain_bgr must be three gains in (0, 4], got {self.wb_gain_bgr}")
        if self.cable_diameter_m is not None and not 0 < self.cable_diameter_m < 0.1:
            raise ValueError(f"cable_diameter_m must be in (0, 0.1), got {self.cable_diameter_m}")

    def sun_dir_ned(self) -> tuple[float, float, float]:
        """Unit vector from the ground towards the sun, NED."""
        el, az = math.radians(self.sun_elevation_deg), math.radians(self.sun_azimuth_deg)
        return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el))


def _uniform_cone(rng: np.random.Generator, max_rad: float) -> tuple[float, float]:
    """(tilt, azimuth) uniform over the spherical cap of half-angle ``max_rad``."""
    c = rng.uniform(math.cos(max_rad), 1.0)
    return math.acos(c), rng.uniform(-math.pi, math.pi)


# area of each patch outline (see renderer._patch_outline) per long-side^2 and aspect
_AREA_PER_SIZE2 = {"ellipse": math.pi / 4, "rect": 1.0, "cross": 0.51, "blob": 0.45}


def patch_with_area(shape: str, area_m2: float, aspect: float = 1.0, **kw: object) -> GroundPatch:
    """A ground patch of ``shape`` whose area is about ``area_m2``."""
    size = math.sqrt(
        area_m2 / (_AREA_PER_SIZE2[shape] * (aspect if shape in ("ellipse", "rect") else 1.0))
    )
    return GroundPatch(size_m=size, shape=shape, aspect=aspect, **kw)  # type: ignore[arg-type]


def random_patches(
    rng: np.random.Generator,
    centre_ne: tuple[float, float],
    spread_m: float,
    n: int,
    load_equiv_m: float,
    *,
    discs: bool = True,
) -> tuple[GroundPatch, ...]:
    """``n`` dark ground patches within ``spread_m`` of ``centre_ne``, as dark as the load.
    ``load_equiv_m`` is the diameter a disc on the ground needs to look as big as the load;
    the patches have 0.7-1.5x that disc's area but are not round (rectangles, crosses,
    irregular blobs, elongated ellipses), or (``discs``) are round and 4.5-8x bigger (outside
    a size gate of 3x)."""
    out = []
    disc = math.pi * (0.5 * load_equiv_m) ** 2
    for _ in range(n):
        shapes = ["rect", "blob", "cross", "ellipse"] + (["disc"] if discs else [])
        shape = str(rng.choice(shapes))
        if shape == "disc":
            shape, aspect, area = "ellipse", 1.0, disc * float(rng.uniform(4.5, 8.0))
        else:
            aspect = float(rng.uniform(0.25, 0.55)) if shape in ("rect", "ellipse") else 1.0
            area = disc * float(rng.uniform(0.7, 1.5))
        dark = int(rng.integers(10, 55))
        out.append(
            patch_with_area(
                shape,
                area,
                aspect,
                ne_m=(
                    centre_ne[0] + float(rng.uniform(-spread_m, spread_m)),
                    centre_ne[1] + float(rng.uniform(-spread_m, spread_m)),
                ),
                angle_rad=float(rng.uniform(0, math.pi)),
                bgr=(dark, dark, dark + int(rng.integers(0, 8))),
                seed=int(rng.integers(0, 2**31)),
            )
        )
    return tuple(out)


# A nearly round flat thing (a stain, a lid, a plate) seen a little obliquely: its aspect.
_LID_ASPECT = (0.6, 1.0)


def flat_ellipses(
    rng: np.random.Generator,
    centre_ne: tuple[float, float],
    spread_m: float,
    n: int,
    load_equiv_m: float,
) -> tuple[GroundPatch, ...]:
    """``n`` flat dark ellipses on the ground of the load's apparent size (0.7-1.5x the
    area of a disc ``load_equiv_m`` across) and nearly round (aspect 0.6-1): a stain, a lid,
    a mat, as a physically based renderer draws a flat ellipsoid. Their outline in one
    frame can be the load's; their flat shading is not a sphere's."""
    disc = math.pi * (0.5 * load_equiv_m) ** 2
    out = []
    for _ in range(n):
        dark = int(rng.integers(10, 55))
        area, aspect, ne, angle = _flat_draw(rng, disc, _LID_ASPECT, centre_ne, spread_m)
        bgr = (dark, dark, dark + int(rng.integers(0, 8)))
        out.append(patch_with_area("ellipse", area, aspect, ne_m=ne, angle_rad=angle, bgr=bgr))
    return tuple(out)


def _flat_draw(
    rng: np.random.Generator,
    disc_m2: float,
    aspect: tuple[float, float],
    centre_ne: tuple[float, float],
    spread_m: float,
) -> tuple[float, float, tuple[float, float], float]:
    """A flat look-alike's draws, in this order: its area (0.7-1.5x ``disc_m2``, the
    area of the disc that looks as big as the load), aspect (within ``aspect``), place
    (within ``spread_m`` of ``centre_ne``) and angle."""
    area = disc_m2 * float(rng.uniform(0.7, 1.5))
    ratio = float(rng.uniform(*aspect))
    ne = (
        centre_ne[0] + float(rng.uniform(-spread_m, spread_m)),
        centre_ne[1] + float(rng.uniform(-spread_m, spread_m)),
    )
    return area, ratio, ne, float(rng.uniform(0, math.pi))


# Look-alikes in the load's colour: flat things of its apparent size a user flying a red,
# yellow or white load meets (a lid, a plate, a sheet of paper; A4 is 0.71 across its
# length). Their colour is the load's times a brightness in the range the load's own disc
# spans (0.6: the bench's shaded side, ambient 0.55-0.75; 1: full sun), each channel
# within +-10 % of it (a different paint; a few hue steps, inside the load's +-12).
LOOKALIKE_KINDS = ("lid", "sheet")
_SHEET_ASPECT = (0.6, 0.8)  # paper, a card, a tile
_LOOKALIKE_BRIGHTNESS = (0.6, 1.0)
_LOOKALIKE_CHANNEL_JITTER = 0.1


def flat_lookalikes(
    rng: np.random.Generator,
    centre_ne: tuple[float, float],
    spread_m: float,
    n: int,
    load_equiv_m: float,
    load_bgr: BGR,
) -> tuple[GroundPatch, ...]:
    """``n`` flat things on the ground in the load's colour ``load_bgr`` and of its
    apparent size (0.7-1.5x the area of a disc ``load_equiv_m`` across, as
    :func:`flat_ellipses`), within ``spread_m`` of ``centre_ne``: lids (nearly round
    ellipses) and sheets (rectangles), see ``LOOKALIKE_KINDS``. In one frame their colour
    and size are the load's; their flat shading and the missing cord are not."""
    disc = math.pi * (0.5 * load_equiv_m) ** 2
    out = []
    for _ in range(n):
        kind = str(rng.choice(LOOKALIKE_KINDS))
        shape, aspect = ("ellipse", _LID_ASPECT) if kind == "lid" else ("rect", _SHEET_ASPECT)
        bright = float(rng.uniform(*_LOOKALIKE_BRIGHTNESS))
        jitter = rng.uniform(-_LOOKALIKE_CHANNEL_JITTER, _LOOKALIKE_CHANNEL_JITTER, 3)
        bgr = tuple(int(min(255.0, c * bright * (1.0 + j))) for c, j in zip(load_bgr, jitter))
        area, ratio, ne, angle = _flat_draw(rng, disc, aspect, centre_ne, spread_m)
        out.append(patch_with_area(shape, area, ratio, ne_m=ne, angle_rad=angle, bgr=bgr))
    return tuple(out)


def load_equivalent_ground_m(cfg: Config, height_m: float) -> float:
    """Diameter of a ground disc (``height_m`` below) that looks as big as the load hanging
    straight down (seen from the attachment point): apparent size goes as size / distance,
    the load is ``L = cable_length_m`` away and the ground ``H = height_m``, so the disc is
    ``D * H / L`` across."""
    return cfg.load.diameter_m * height_m / cfg.load.cable_length_m


def random_scene(
    rng: np.random.Generator,
    cfg: Config,
    swing_max_deg: float = 35.0,
    attitude_max_deg: float = 25.0,
    *,
    noise: bool = True,
    distractors: bool = True,
    hard: bool = False,
    jpeg: bool = False,
) -> Scene:
    """A random scene for benchmarks and tests: swing uniform over the cap up to
    ``swing_max_deg``, roll and pitch uniform in ±``attitude_max_deg``, any yaw, the gimbal
    from ``cfg.mount.gimbal`` (servo: its steady state plus a random lag of up to 3°),
    height 1.5-4 m, random ground, sun and exposure; ``distractors`` adds dark non-round
    ground patches and sometimes a coloured ball; ``hard`` widens exposure and sun ranges,
    adds blur and more distractors; ``noise`` adds sensor noise."""
    amax = math.radians(attitude_max_deg)
    att = Attitude(
        float(rng.uniform(-amax, amax)),
        float(rng.uniform(-amax, amax)),
        float(rng.uniform(-math.pi, math.pi)),
    )
    mode = cfg.mount.gimbal
    g = gimbal_for_mode(mode, att, None, cfg.mount.servo)
    if mode == "servo":
        lag = math.radians(3.0)
        g = (g[0] + float(rng.uniform(-lag, lag)), g[1] + float(rng.uniform(-lag, lag)))
    tilt, az = _uniform_cone(rng, math.radians(swing_max_deg))
    length = cfg.load.cable_length_m
    load = (
        length * math.sin(tilt) * math.cos(az),
        length * math.sin(tilt) * math.sin(az),
        length * math.cos(tilt),
    )
    height = length + float(rng.uniform(0.5, 3.0))
    ne = (float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)))
    patches: tuple[GroundPatch, ...] = ()
    objects: tuple[SceneObject, ...] = ()
    if distractors:
        n = int(rng.integers(0, 3 if not hard else 6))
        patches = random_patches(rng, ne, 0.5 * height, n, load_equivalent_ground_m(cfg, height))
        if rng.uniform() < (0.2 if not hard else 0.5):
            objects = (
                SceneObject(
                    ned_m=(
                        ne[0] + float(rng.uniform(-1, 1)),
                        ne[1] + float(rng.uniform(-1, 1)),
                        height - 0.1,
                    ),
                    size_m=0.2,
                    shape=str(rng.choice(["sphere", "box"])),
                    bgr=(
                        int(rng.integers(0, 80)),
                        int(rng.integers(60, 200)),
                        int(rng.integers(120, 255)),
                    ),
                ),
            )
    gain = float(rng.uniform(0.55, 1.6) if hard else rng.uniform(0.85, 1.2))
    return Scene(
        attitude=att,
        gimbal_rad=g,
        load_ned_m=load,
        height_above_ground_m=height,
        vehicle_ne_m=ne,
        ground_seed=int(rng.integers(0, 3)),
        sun_elevation_deg=float(rng.uniform(15, 85) if hard else rng.uniform(40, 85)),
        sun_azimuth_deg=float(rng.uniform(0, 360)),
        ambient=float(rng.uniform(0.3, 0.6) if hard else rng.uniform(0.55, 0.75)),
        exposure_gain=gain,
        shadows=True,
        patches=patches,
        objects=objects,
        noise_sigma=float(rng.uniform(1.0, 5.0)) if noise else 0.0,
        noise_seed=int(rng.integers(0, 2**31)),
        blur_px=float(rng.uniform(0, 6)) if hard else 0.0,
        blur_angle_rad=float(rng.uniform(0, math.pi)),
        jpeg_quality=int(rng.integers(60, 95)) if jpeg else None,
        load_shape=cfg.load.shape,
    )
