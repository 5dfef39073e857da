"""Vehicle configuration: YAML into frozen dataclasses, declared once.

Every key is a dataclass field with a default and, where it has one, a range
(``field(metadata=...)`` through :func:`key`). Units are in the key names (``_deg``,
``_us``, ``_m``, ``_s``); degrees are converted to radians by the code that uses them, once.
Unknown keys and out-of-range values raise :class:`ConfigError`, which names the key, the
value and what is allowed.

Sections (docs/design.md §5): ``vehicle``, ``camera``, ``mount``, ``load``, ``detect``,
``control``, plus ``capture``, ``bus``, ``fc``, ``blackbox`` and ``estimate`` beside them.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from loadcam.errors import ConfigError as ConfigError  # re-exported for callers of load_config
from loadcam.schema import SELECTABLE_MODES

VEHICLE_ID_RE = re.compile(r"^[a-z0-9_-]+$")
CONTROL_MODES = tuple(str(m) for m in SELECTABLE_MODES)


def key(
    default: Any = dataclasses.MISSING,
    *,
    factory: Any = dataclasses.MISSING,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[Any, ...] | None = None,
    length: int | tuple[int, int] | None = None,
    auto: bool = False,
    doc: str = "",
) -> Any:
    """Declare a config key: default, numeric range ``lo..hi`` (inclusive, applied to every
    element of a list), allowed ``choices``, list ``length`` (n or (min, max)) and a doc line.
    ``auto``: the key is ``X | None`` and None (``null`` in YAML) means "derive it"; 0, the
    old spelling of auto, is refused with that hint so an old config cannot change meaning."""
    meta = {"lo": lo, "hi": hi, "choices": choices, "length": length, "auto": auto, "doc": doc}
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class VehicleConfig:
    id: str = key("sim1", doc="vehicle id used in Zenoh keys: [a-z0-9_-]+")

    def __post_init__(self) -> None:
        if not VEHICLE_ID_RE.match(self.id):
            raise ConfigError(f"vehicle.id must match [a-z0-9_-]+, got {self.id!r}")


@dataclass(frozen=True)
class CameraConfig:
    model: str = key("pinhole", choices=("pinhole", "fov_linear"), doc="camera model")
    image_size: list[int] = key(
        factory=lambda: [640, 480], lo=16, hi=8192, length=2, doc="[width, height] px"
    )
    camera_matrix: list[list[float]] = key(
        factory=lambda: [[554.26, 0.0, 319.5], [0.0, 554.26, 239.5], [0.0, 0.0, 1.0]],
        doc="3x3 intrinsics [[fx,0,cx],[0,fy,cy],[0,0,1]] (pinhole)",
    )
    dist_coeffs: list[float] = key(
        factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0],
        length=(4, 14),
        doc="OpenCV distortion k1 k2 p1 p2 [k3 ...] (pinhole)",
    )
    diagonal_fov_deg: float = key(78.0, lo=1.0, hi=179.0, doc="fov_linear: diagonal FOV")
    rotation_about_axis_deg: float = key(
        0.0, lo=-360.0, hi=360.0, doc="camera rotation about its optical axis vs the default mount"
    )
    fps: float = key(30.0, lo=1.0, hi=1000.0, doc="capture rate requested from a real camera")
    fourcc: str = key("MJPG", doc="capture pixel format requested from a real camera")
    latency_ms: float = key(40.0, lo=0.0, hi=1000.0, doc="capture-to-grab latency")

    def __post_init__(self) -> None:
        m = self.camera_matrix
        ok = (
            isinstance(m, list)
            and len(m) == 3
            and all(isinstance(r, list) and len(r) == 3 for r in m)
            and all(_is_number(v) for r in m for v in r)
        )
        if not ok:
            raise ConfigError(
                f"camera.camera_matrix must be a 3x3 list of numbers, got {self.camera_matrix!r}"
            )
        if m[0][0] <= 0 or m[1][1] <= 0:
            raise ConfigError(f"camera.camera_matrix fx and fy must be > 0, got {m!r}")
        if len(self.fourcc) != 4:
            raise ConfigError(f"camera.fourcc must be 4 characters, got {self.fourcc!r}")


@dataclass(frozen=True)
class ServoGimbalConfig:
    roll_limit_deg: float = key(35.0, lo=0.0, hi=90.0, doc="servo gimbal roll travel, +-")
    pitch_limit_deg: float = key(35.0, lo=0.0, hi=90.0, doc="servo gimbal pitch travel, +-")
    time_constant_s: float = key(0.06, lo=0.0, hi=2.0, doc="first-order servo lag")
    us_per_rad: float = key(
        636.6, lo=1.0, hi=5000.0, doc="PWM gain: µs per rad of servo angle around 1500 µs"
    )
    roll_channel: int = key(6, lo=5, hi=18, doc="RC channel (1-based) driving the roll servo")
    pitch_channel: int = key(7, lo=5, hi=18, doc="RC channel (1-based) driving the pitch servo")


@dataclass(frozen=True)
class MountConfig:
    gimbal: str = key("level", choices=("level", "servo", "fixed"), doc="gimbal mode")
    camera_from_attachment_m: list[float] = key(
        factory=lambda: [0.0, 0.0, -0.05],
        lo=-5.0,
        hi=5.0,
        length=3,
        doc="camera position relative to the cable attachment point, body FRD",
    )
    servo: ServoGimbalConfig = key(factory=ServoGimbalConfig, doc="servo gimbal model")


@dataclass(frozen=True)
class LoadConfig:
    cable_length_m: float = key(1.0, lo=0.05, hi=50.0, doc="attachment point to load centre")
    diameter_m: float = key(0.10, lo=0.005, hi=5.0, doc="the load's size across")
    mass_kg: float = key(0.126, lo=0.0, hi=100.0, doc="load mass (simulator, controller defaults)")
    shape: str = key("sphere", choices=("sphere", "box"), doc="load shape (renderer)")
    cable_diameter_m: float = key(
        0.003, lo=0.0002, hi=0.05, doc="the cable's thickness (renderer; the detector's slit size)"
    )
    cable_rgb: list[int] = key(
        factory=lambda: [40, 40, 40], lo=0, hi=255, length=3, doc="the cable's colour, R G B"
    )
    cable_visible: bool = key(
        True,
        doc="whether the camera sees the cable (its colour and thickness above); false for a "
        "line too thin to show (monofilament) or a scene drawn without one: the detector then "
        "takes no evidence from the cord",
    )


@dataclass(frozen=True)
class DetectConfig:
    hsv_lo: list[int] = key(factory=lambda: [0, 0, 0], length=3, doc="HSV lower bound")
    hsv_hi: list[int] = key(factory=lambda: [179, 255, 60], length=3, doc="HSV upper bound")
    min_area_px: int = key(40, lo=1, hi=10_000_000, doc="smallest blob area accepted")
    max_area_px: int = key(0, lo=0, hi=100_000_000, doc="largest blob area; 0 = no limit")
    kernel_px: int = key(5, lo=1, hi=51, doc="morphology kernel size (elliptic)")
    erode_iterations: int = key(1, lo=0, hi=10, doc="erosion passes (opening)")
    dilate_iterations: int = key(1, lo=0, hi=10, doc="dilation passes")
    min_circularity: float = key(
        0.55, lo=0.0, hi=1.0, doc="soft gate on the convex hull's 4*pi*A/P^2; 0 disables"
    )
    min_solidity: float = key(
        0.6, lo=0.0, hi=1.0, doc="soft gate on the blob's area / its convex hull's; 0 disables"
    )
    min_fill: float = key(
        0.66, lo=0.0, hi=1.0, doc="soft gate on the share of the fitted ellipse the blob fills"
    )
    size_gate: float = key(
        2.0,
        lo=0.0,
        hi=100.0,
        doc="accept blobs whose area is within [1/g, g] x the size expected from "
        "cable length and load diameter; 0 disables",
    )
    roi: bool = key(True, doc="search a window around the prediction while tracking")
    roi_scale: float = key(3.0, lo=1.5, hi=50.0, doc="ROI side as a multiple of the blob size")
    max_frame_fraction: float = key(
        0.25,
        lo=0.0001,
        hi=1.0,
        doc="largest blob as a share of the image (a black frame is not a load)",
    )
    lost_after_frames: int = key(
        5, lo=1, hi=1000, doc="misses in a row before the tracker drops its prediction"
    )
    sphere_correction: bool = key(
        True,
        doc="move the blob centroid to the projection of the sphere's centre (off-axis ellipse)",
    )
    min_axis_ratio: float = key(
        0.6, lo=0.0, hi=1.0, doc="soft gate on the fitted ellipse's minor/major axis; 0 disables"
    )
    max_ellipse_residual_px: float = key(
        1.0,
        lo=0.0,
        hi=100.0,
        doc="soft gate on the RMS distance of the outline's inliers from the robustly "
        "fitted ellipse, px; 0 disables",
    )
    max_outline_mismatch: float = key(
        0.35,
        lo=0.0,
        hi=2.0,
        doc="soft gate on how far the fitted ellipse's shape (axis ratio and direction) is "
        "from the outline a sphere projects to at that pixel (0 = same, 0.31 = a circle "
        "against a 0.75 ellipse, 0.45 against a 0.6 one); needs the tracker's geometry; "
        "0 disables",
    )
    min_shading: float = key(
        0.01,
        lo=0.0,
        hi=1.0,
        doc="soft gate on the load's shading while acquiring: the spread of V a lit sphere's "
        "normals explain across the inner 70 % of the blob, over its mean V (a sphere 0.007-0.3, "
        "a flat patch of the same outline about 0.01); 0.04 is needed when the outline is off "
        "the sphere's; needs the tracker's geometry; 0 disables (for a flat printed target)",
    )
    min_cord_across: float = key(
        0.1,
        lo=0.0,
        hi=1.0,
        doc="soft gate while acquiring, when load.cable_rgb is outside the HSV range (a light "
        "cord on a dark load, a dark one on a coloured load): the share of the cord's image "
        "over the blob, from the load's top to its rim, that shows it (out of the range or "
        "of another grey: a flat patch has none there); set load.cable_rgb to your cord's "
        "colour; needs the tracker's geometry; 0 disables",
    )
    edge_fit: bool = key(
        True,
        doc="a blob cut by the image edge: centre from the ellipse fitted to its uncut outline",
    )
    merged_fit: bool = key(
        True,
        doc="a blob too big or not round: look for the load's rim in its outline (merged with a patch)",
    )
    coarse: bool = key(
        True, doc="full-frame search: find candidate regions on a half-size image first"
    )
    adaptive: bool = key(
        False,
        doc="re-centre the V window on the load's own pixels of confident detections "
        "(auto-exposure, clouds; docs/vision.md); off until the benchmark shows it helps",
    )
    v_floor_contrast: float = key(
        1.6,
        lo=0.0,
        hi=20.0,
        doc="a light load's V floor (hsv_lo V > 0) follows the exposure down: it is lowered "
        "to this x the frame's median V when that is lower (auto-exposure, a cloud darken "
        "the ground and the load alike); never raised; 0 disables",
    )
    v_ceiling_contrast: float = key(
        0.6,
        lo=0.0,
        hi=1.0,
        doc="a dark load's V ceiling (hsv_lo V = 0) follows the exposure down: it is lowered "
        "to this x the frame's median V when that is lower (a dark frame's ground would enter "
        "the mask and join the load); never raised; 0 disables",
    )
    min_score: float = key(
        0.3,
        lo=0.0,
        hi=1.0,
        doc="accept the best blob whose score (size x shape x distance to the prediction, "
        "each a soft gate that is 0.5 at its key's value) is at least this; the message's "
        "confidence",
    )

    def __post_init__(self) -> None:
        for name in ("hsv_lo", "hsv_hi"):
            v = getattr(self, name)
            if not (
                isinstance(v, list)
                and len(v) == 3
                and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
                and 0 <= v[0] <= 179
                and 0 <= v[1] <= 255
                and 0 <= v[2] <= 255
            ):
                raise ConfigError(
                    f"detect.{name} must be three ints in 0..179/0..255/0..255, got {v!r}"
                )
        for i, name in ((1, "saturation"), (2, "value")):
            if self.hsv_lo[i] > self.hsv_hi[i]:
                raise ConfigError(
                    f"detect.hsv_lo {name} ({self.hsv_lo[i]}) is above hsv_hi's "
                    f"({self.hsv_hi[i]}): nothing would be detected (only hue wraps round), "
                    f"got {self.hsv_lo!r}..{self.hsv_hi!r}"
                )
        if self.max_area_px and self.max_area_px < self.min_area_px:
            raise ConfigError(
                f"detect.max_area_px must be 0 or >= min_area_px ({self.min_area_px}), "
                f"got {self.max_area_px}"
            )


@dataclass(frozen=True)
class ControlConfig:
    rate_hz: float = key(100.0, lo=1.0, hi=1000.0, doc="control loop rate")
    max_angle_deg: float = key(30.0, lo=1.0, hi=80.0, doc="eq 4.16: RC span is +-max angle")
    max_yaw_rate_deg_s: float = key(180.0, lo=1.0, hi=2000.0, doc="eq 4.22: RC span yaw rate")
    hover_throttle_us: float = key(1360.0, lo=1000.0, hi=2000.0, doc="eqs 4.19-4.20")
    min_throttle_us: float = key(1000.0, lo=900.0, hi=1500.0, doc="lowest throttle sent")
    max_throttle_us: float = key(1900.0, lo=1000.0, hi=2100.0, doc="highest throttle sent")
    mass_kg: float = key(0.84, lo=0.01, hi=100.0, doc="vehicle with the load attached")
    rcmap: str = key("AETR", doc="the FC's channel order for SET_RAW_RC (letters A E T R)")
    # --- position PID with dynamic inversion (eqs 4.13-4.22); defaults: closed loop
    # s^2 + kd s + kp with wn ~ 1.4 rad/s, zeta ~ 0.9 (faster than the thesis' ~4 s settling:
    # the swing law's two modes share the loop's damping, docs/control.md, issue 12)
    kp_xy_per_s2: float = key(2.0, lo=0.0, hi=50.0, doc="eq 4.13 horizontal P: m/s^2 per m")
    ki_xy_per_s3: float = key(0.15, lo=0.0, hi=50.0, doc="eq 4.13 horizontal I: m/s^2 per m.s")
    kd_xy_per_s: float = key(2.5, lo=0.0, hi=50.0, doc="eq 4.13 horizontal D: m/s^2 per m/s")
    kp_z_per_s2: float = key(2.0, lo=0.0, hi=50.0, doc="eq 4.13 vertical P")
    ki_z_per_s3: float = key(0.4, lo=0.0, hi=50.0, doc="eq 4.13 vertical I (learns hover throttle)")
    kd_z_per_s: float = key(2.5, lo=0.0, hi=50.0, doc="eq 4.13 vertical D")
    kp_yaw_per_s: float = key(1.0, lo=0.0, hi=50.0, doc="eq 4.21 heading P: rad/s per rad")
    i_limit_xy_m_s2: float = key(1.0, lo=0.0, hi=20.0, doc="anti-windup: largest horizontal I term")
    i_limit_z_m_s2: float = key(2.0, lo=0.0, hi=20.0, doc="anti-windup: largest vertical I term")
    i_zone_xy_m: float = key(
        0.5, lo=0.0, hi=100.0, doc="horizontal I only while |error| is below this; 0 = always"
    )
    d_filter_s: float = key(0.05, lo=0.0, hi=2.0, doc="first-order filter on the measured rate")
    max_tilt_deg: float = key(20.0, lo=1.0, hi=80.0, doc="tilt command limit (<= max_angle_deg)")
    max_tilt_rate_deg_s: float = key(180.0, lo=1.0, hi=5000.0, doc="roll/pitch command slew limit")
    max_accel_z_m_s2: float = key(3.0, lo=0.1, hi=20.0, doc="vertical acceleration command limit")
    max_throttle_rate_us_s: float = key(800.0, lo=1.0, hi=100000.0, doc="throttle slew limit")
    max_climb_m_s: float = key(
        1.0, lo=0.0, hi=20.0, doc="height reference climbs at most this fast; 0 = no limit"
    )
    max_descent_m_s: float = key(
        0.7, lo=0.0, hi=20.0, doc="height reference descends at most this fast; 0 = no limit"
    )
    # --- swing damping (eqs 7.34-7.35) and the pendulum filter; null = per cable length L
    # (scaled by the pendulum frequency w = sqrt(g/L) against wn = sqrt(kp_xy); control.md)
    swing_gain: float = key(
        2.0,
        lo=0.0,
        hi=5.0,
        doc="k_psl: setpoint moves by k_psl*(load-vehicle); used as is while w <= 2.6*wn "
        "(L >= 0.98 m at kp_xy 1.5), times (2.6*wn/w)^4 for shorter cables; 0 = off",
    )
    swing_rate_gain_s: float | None = key(
        None,
        lo=0.001,
        hi=10.0,
        auto=True,
        doc="lead tau on the swing rate; null = auto: k_psl*tau = 1.4/wn (1.14 s at kp_xy 1.5)",
    )
    swing_filter_s: float = key(
        0.1, lo=0.0, hi=5.0, doc="first-order filter on the setpoint offset"
    )
    swing_max_offset_m: float | None = key(
        None, lo=0.001, hi=20.0, auto=True, doc="offset limit; null = 1.0*L"
    )
    swing_estimator: str = key(
        "kalman", choices=("kalman", "none"), doc="pendulum Kalman filter, or raw load (thesis)"
    )
    swing_bridge_s: float = key(0.3, lo=0.0, hi=2.0, doc="longest detection gap the filter bridges")
    swing_meas_noise_rad: float = key(0.02, lo=0.0001, hi=1.0, doc="load angle measurement noise")
    swing_process_noise: float = key(2.0, lo=0.0, hi=1000.0, doc="swing accel noise, rad^2/s^3")
    swing_gate_sigma: float = key(
        6.0, lo=0.0, hi=100.0, doc="refuse a load angle this many sigma off the filter; 0 = off"
    )
    swing_law: str = key(
        "accel",
        choices=("accel", "offset"),
        doc="accel: swing feedback on the acceleration command, placed on the vehicle + "
        "pendulum model (swing_damping_ratio); offset: eq 7.34 setpoint offset (swing_gain)",
    )
    swing_damping_ratio: float = key(
        0.3, lo=0.0, hi=1.0, doc="accel law: closed-loop damping ratio of the pendulum mode"
    )
    swing_accel_scale: float = key(
        1.0, lo=0.0, hi=3.0, doc="accel law: scale on the placed swing gains (1 = as placed)"
    )
    swing_lead_s: float = key(
        0.1,
        lo=0.0,
        hi=0.5,
        doc="accel law: damp the swing predicted this far ahead (the attitude loop's lag)",
    )
    fc_attitude_omega_rad_s: float | None = key(
        None,
        lo=1.0,
        hi=200.0,
        doc="accel law: the FC's angle-mode response the swing gains are placed on "
        "(natural frequency); null = an ideal attitude loop (the closed form, control.md)",
    )
    fc_attitude_damping: float = key(
        0.25, lo=0.05, hi=3.0, doc="accel law: damping ratio of that angle-mode response"
    )
    fc_attitude_delay_s: float = key(
        0.0, lo=0.0, hi=0.3, doc="accel law: delay of that response (RC link + FC)"
    )
    attitude_mismatch_m_s2: float = key(
        1.5,
        lo=0.0,
        hi=20.0,
        doc="flag attitude_mismatch and hold the swing term off while the vehicle's "
        "acceleration (pose) and the one the FC's attitude gives differ by more than this "
        "(low-passed 0.5 s; 1.5 = a horizon ~8 deg off); 0 = no check",
    )
    attitude_mismatch_s: float = key(1.0, lo=0.0, hi=30.0, doc="... for longer than this")
    swing_reference: str = key(
        "absolute",
        choices=("absolute", "equilibrium"),
        doc="damp the whole swing angle, or the swing about the lean the path's "
        "acceleration needs (trajectories)",
    )
    swing_shaper: str = key(
        "zvd",
        choices=("none", "zv", "zvd"),
        doc="input shaping of setpoint steps and trajectories in the swing-free modes",
    )
    swing_shaper_min_cable_m: float = key(
        1.0,
        lo=0.0,
        hi=20.0,
        doc="the shaper is built for a cable at least this long: a shorter one gets the "
        "longer shaper, which smooths a trajectory more (less lean, more tracking error); "
        "0 = always the cable's own",
    )
    adapt_cable: bool = key(
        False, doc="the swing gains follow the cable length identified in flight"
    )
    cable_warn_fraction: float = key(
        0.1,
        lo=0.01,
        hi=1.0,
        doc="warn (flag cable_mismatch) when the identified length is this far from "
        "load.cable_length_m",
    )
    load_timeout_s: float | None = key(
        None, lo=0.001, hi=5.0, auto=True, doc="load stale after; null = 3 camera frames"
    )
    load_stream_timeout_s: float | None = key(
        None,
        lo=0.001,
        hi=5.0,
        auto=True,
        doc="no load message at all for this long (tracker gone): swing term off at once, "
        "no bridging; null = 3 camera frames",
    )
    # --- inputs, safety, modes
    pose_source: str = key("bus", choices=("bus", "msp"), doc="vehicle/pose on the bus or MSP GPS")
    pose_timeout_s: float = key(0.2, lo=0.005, hi=5.0, doc="pose older than this is stale")
    pose_jump_m: float = key(
        0.5, lo=0.01, hi=100.0, doc="a pose this far from the last is rejected"
    )
    failsafe_hold_s: float = key(2.0, lo=0.0, hi=60.0, doc="failsafe: level + hover this long")
    failsafe_descent_us: float = key(40.0, lo=0.0, hi=500.0, doc="failsafe: then hover minus this")
    manual_source: str = key(
        "rc", choices=("rc", "bus"), doc="pilot radio via MSP_RC, or control/manual"
    )
    manual_timeout_s: float = key(
        0.5, lo=0.05, hi=10.0, doc="control/manual older than this: failsafe"
    )
    stick_deadband_us: float = key(
        100.0, lo=5.0, hi=500.0, doc="stick move that hands over to manual"
    )
    rc_echo_s: float = key(
        0.1,
        lo=0.0,
        hi=1.0,
        doc="manual_source rc: MSP_RC within the deadband of any frame sent this recently is "
        "loadcam's own echo, not the pilot (the FC's RX task reads back late)",
    )
    mode_channel: int = key(0, lo=0, hi=18, doc="RC channel (1-based) of the mode switch; 0 = none")
    mode_channel_modes: list[str] = key(
        factory=lambda: ["manual", "position_hold", "swing_free_loiter"],
        length=(1, 6),
        doc="modes of the switch positions, low to high (1000-2000 split evenly)",
    )
    arm_channel: int = key(5, lo=5, hi=18, doc="RC channel (1-based) that arms the FC")
    arm_us: float = key(1800.0, lo=1000.0, hi=2000.0, doc="arm channel value when armed")
    disarm_us: float = key(1000.0, lo=1000.0, hi=2000.0, doc="arm channel value when disarmed")
    arm_confirm_s: float = key(
        3.0,
        lo=0.1,
        hi=60.0,
        doc="the FC must report armed within this, or loadcam disarms (until then: idle "
        "throttle, arm switch re-toggled every second)",
    )
    initial_mode: str = key(
        "position_hold", choices=("manual", "position_hold"), doc="mode at start (never armed)"
    )
    traj_lead_in_s: float = key(3.0, lo=0.0, hi=60.0, doc="smooth move onto a trajectory's start")
    state_hz: float = key(20.0, lo=0.5, hi=1000.0, doc="control/state publish rate")

    def __post_init__(self) -> None:
        bad = [m for m in self.mode_channel_modes if m not in CONTROL_MODES]
        if bad:
            raise ConfigError(
                f"control.mode_channel_modes must be modes from {', '.join(CONTROL_MODES)}, "
                f"got {bad[0]!r}"
            )
        if sorted(self.rcmap) != sorted("AETR"):
            raise ConfigError(
                f"control.rcmap must be a permutation of AETR (e.g. AETR, TAER), got {self.rcmap!r}"
            )
        if self.min_throttle_us >= self.max_throttle_us:
            raise ConfigError(
                "control.min_throttle_us must be below control.max_throttle_us, got "
                f"{self.min_throttle_us} >= {self.max_throttle_us}"
            )


@dataclass(frozen=True)
class CaptureConfig:
    reconnect_min_s: float = key(0.5, lo=0.01, hi=60.0, doc="camera reconnect backoff start")
    reconnect_max_s: float = key(5.0, lo=0.01, hi=600.0, doc="camera reconnect backoff cap")
    first_frame_timeout_s: float = key(
        10.0,
        lo=0.0,
        hi=3600.0,
        doc="a camera that gives no first frame within this stops the command (exit 1; "
        "systemd restarts it); after the first frame it reconnects for ever; 0 = never stop",
    )


@dataclass(frozen=True)
class BusConfig:
    mode: str = key("peer", choices=("peer", "client"), doc="Zenoh session mode")
    listen: list[str] = key(
        factory=lambda: ["tcp/127.0.0.1:7447"], doc="endpoints the local processes listen on"
    )
    connect: list[str] = key(factory=list, doc="endpoints to connect to (retried forever)")
    ground_listen: list[str] = key(
        factory=list, doc="extra endpoints for the ground link (e.g. tls/0.0.0.0:7448)"
    )
    multicast_scouting: bool = key(False, doc="Zenoh multicast scouting")
    zenoh_config: str = key("", doc="optional Zenoh JSON5 file merged first (TLS, auth, ACL)")
    preview_hz: float = key(2.0, lo=0.0, hi=60.0, doc="preview JPEG rate while subscribed")
    status_hz: float = key(2.0, lo=0.1, hi=50.0, doc="status message rate")
    command_rate_hz: float = key(
        20.0,
        lo=0.1,
        hi=100_000.0,
        doc="on-demand topics (control/mode, config/detect, ...): messages/s a process takes "
        "per topic; the excess is dropped before decoding and counted as rate_limited",
    )
    command_burst: int = key(
        200, lo=1, hi=1_000_000, doc="on-demand messages taken back to back before the rate bites"
    )
    max_message_bytes: int = key(
        65536,
        lo=1024,
        hi=16_777_216,
        doc="largest JSON message taken; bigger ones are dropped undecoded (too_big)",
    )


@dataclass(frozen=True)
class FcConfig:
    url: str = key("sim", doc="flight-controller link: serial:///dev/ttyX?baud=N, tcp://H:P, sim")
    timeout_s: float = key(0.1, lo=0.001, hi=10.0, doc="per-request reply timeout")
    retries: int = key(2, lo=0, hi=20, doc="retries per request before it fails")
    msp_version: int = key(1, choices=(1, 2), doc="MSP version of requests (replies follow the FC)")
    reconnect_min_s: float = key(0.1, lo=0.01, hi=10.0, doc="first backoff after a link loss")
    reconnect_max_s: float = key(2.0, lo=0.01, hi=60.0, doc="backoff cap (doubles up to it)")
    down_after: int = key(
        3, lo=0, hi=100, doc="timed-out requests in a row that count as a lost link; 0 = never"
    )
    max_payload: int = key(4096, lo=64, hi=65535, doc="largest MSP payload accepted, bytes")
    sim_serial_rate_hz: float = key(
        1000.0,
        lo=0.0,
        hi=10000.0,
        doc="the simulated FC answers one MSP command per run of its serial task at this rate, "
        "as Betaflight does at serial_update_rate_hz (default 100; docs/fc-setup.md asks "
        "for 1000); 0 = answer at once",
    )


@dataclass(frozen=True)
class BlackboxConfig:
    dir: str = key("logs", doc="folder for black-box CSV logs")
    max_bytes: int = key(50_000_000, lo=10_000, hi=10_000_000_000, doc="rotate at this size")
    flush_s: float = key(0.5, lo=0.01, hi=1.0, doc="flush period")
    enabled: bool = key(True, doc="write a black-box CSV while `loadcam control` runs")
    keep_files: int = key(20, lo=1, hi=10000, doc="rotated logs kept (oldest deleted)")


@dataclass(frozen=True)
class AirframeConfig:
    """The rigid-body QUADX flown by ``loadcam sim --fc betaflight-sitl`` (loadcam/sim/quadx.py).
    Mass is control.mass_kg - load.mass_kg, thrust sim.max_thrust_to_weight, motor lag
    sim.motor_time_constant_s; defaults: the thesis' 0.84 kg quadrotor on a 450 mm frame."""

    inertia_kg_m2: list[float] = key(
        factory=lambda: [0.006, 0.006, 0.011],
        lo=1e-5,
        hi=10.0,
        length=3,
        doc="principal moments of inertia about body x, y, z",
    )
    arm_length_m: float = key(0.225, lo=0.03, hi=2.0, doc="centre to motor axis (450 mm frame)")
    thrust_curve_expo: float = key(
        0.7, lo=0.0, hi=1.0, doc="motor thrust T_max*(k u^2 + (1-k) u) of command u: k"
    )
    yaw_torque_per_thrust_m: float = key(
        0.016, lo=0.0, hi=0.2, doc="rotor drag torque per newton of thrust (yaw authority)"
    )
    rate_damping_n_m_s: float = key(
        0.0, lo=0.0, hi=1.0, doc="aerodynamic damping of the body rates, N m per rad/s"
    )
    roll_pitch_rate_deg_s: float = key(
        200.0, lo=10.0, hi=2000.0, doc="firmware roll/pitch rate at full stick (linear curve)"
    )
    pid_profile: str = key(
        "quad450",
        choices=("default", "quad450"),
        doc="PID profile in the generated config: Betaflight's defaults, or quad450 "
        "(yaw P 135, angle_p_gain 100, angle_feedforward 0: see loadcam/sim/sitl.py)",
    )


@dataclass(frozen=True)
class SimConfig:
    physics_hz: float = key(500.0, lo=100.0, hi=5000.0, doc="simulator RK4 step rate")
    cable_length_m: float | None = key(
        None,
        lo=0.05,
        hi=50.0,
        auto=True,
        doc="the simulated cable's true length; null = load.cable_length_m (set it to fly "
        "with a wrong config)",
    )
    start_ned_m: list[float] = key(
        factory=lambda: [0.0, 0.0, -1.8], lo=-1000.0, hi=0.0, length=3, doc="vehicle start, NED"
    )
    min_load_height_m: float = key(
        0.5, lo=0.0, hi=100.0, doc="start higher if the load would hang lower than this"
    )
    gear_height_m: float = key(
        0.15, lo=0.01, hi=5.0, doc="attachment point height when the vehicle stands landed"
    )
    max_thrust_to_weight: float = key(2.5, lo=1.05, hi=10.0, doc="thrust at full throttle / weight")
    motor_time_constant_s: float = key(0.03, lo=0.001, hi=1.0, doc="first-order thrust lag")
    attitude_omega_rad_s: float = key(15.0, lo=1.0, hi=200.0, doc="angle-mode natural frequency")
    attitude_damping: float = key(0.9, lo=0.1, hi=3.0, doc="angle-mode damping ratio")
    attitude_max_rate_deg_s: float = key(300.0, lo=10.0, hi=2000.0, doc="roll/pitch rate limit")
    yaw_time_constant_s: float = key(0.1, lo=0.005, hi=2.0, doc="yaw-rate first-order lag")
    rc_deadband_us: float = key(0.0, lo=0.0, hi=100.0, doc="FC stick deadband around 1500")
    vehicle_drag_n_s2_m2: float = key(0.05, lo=0.0, hi=10.0, doc="quadratic drag, vehicle")
    load_drag_n_s2_m2: float = key(0.005, lo=0.0, hi=10.0, doc="quadratic drag, load")
    wind_ned_m_s: list[float] = key(
        factory=lambda: [0.0, 0.0, 0.0], lo=-30.0, hi=30.0, length=3, doc="mean wind, NED"
    )
    gust_sigma_m_s: float = key(0.0, lo=0.0, hi=20.0, doc="gust std per axis (0 = calm)")
    gust_tau_s: float = key(2.0, lo=0.05, hi=60.0, doc="gust correlation time")
    pose_rate_hz: float = key(100.0, lo=20.0, hi=1000.0, doc="vehicle/pose (mocap-like) rate")
    pose_noise_m: float = key(0.002, lo=0.0, hi=1.0, doc="vehicle/pose position noise std")
    pose_vel_noise_m_s: float = key(
        0.0, lo=0.0, hi=5.0, doc="vehicle/pose velocity noise std (0: the true velocity)"
    )
    attitude_noise_deg: float = key(0.1, lo=0.0, hi=10.0, doc="FC attitude noise std")
    fc_horizon_error_deg: list[float] = key(
        factory=lambda: [0.0, 0.0],
        lo=-30.0,
        hi=30.0,
        length=2,
        doc="the FC's attitude estimate is off by (roll, pitch): angle mode holds the wrong "
        "horizon (true attitude = command - error) and the FC reports true + error",
    )
    truth_rate_hz: float = key(100.0, lo=1.0, hi=1000.0, doc="sim/truth rate")
    jpeg_quality: int = key(90, lo=10, hi=100, doc="camera/frame JPEG quality")
    seed: int = key(1, lo=0, hi=2**31 - 1, doc="noise and gust seed")
    sitl_rt_priority: int = key(
        20,
        lo=0,
        hi=98,
        doc="--fc betaflight-sitl: SCHED_FIFO priority of the bridge process (physics + FDM) "
        "and the firmware, loadcam control one below; 0 = normal scheduling (also what "
        "runs, with one warning line, where real-time priority is not permitted)",
    )
    airframe: AirframeConfig = key(
        factory=AirframeConfig, doc="rigid-body QUADX for --fc betaflight-sitl"
    )


@dataclass(frozen=True)
class SecurityConfig:
    keys_dir: str = key("", doc="folder written by `loadcam keys` (CA, certificates, credentials)")
    ground_listen: str = key(
        "tls/0.0.0.0:7448", doc="the gateway's TLS endpoint for the ground laptop"
    )
    ground_user: str = key("ground", doc="user name the ground laptop authenticates with")
    mtls: bool = key(True, doc="require the ground laptop's client certificate (mutual TLS)")


@dataclass(frozen=True)
class EstimateConfig:
    model: str = key(
        "", doc="swing model file from `loadcam train` (echo state network); '' = none"
    )
    max_error_rad: float = key(
        0.1,
        lo=0.0,
        hi=1.0,
        doc="a camera-free swing estimate is used only below this predicted error",
    )
    physics: bool = key(True, doc="use the physics predictor (pendulum on measured acceleration)")
    physics_error_rate_rad_s: float | None = key(
        None,
        lo=0.0001,
        hi=10.0,
        auto=True,
        doc="predictor's error growth; null = the model file's, else 0.05",
    )
    online: bool = key(True, doc="refine the network's readout in flight while vision is valid")
    forget_s: float = key(300.0, lo=1.0, hi=1e6, doc="on-line refinement forgetting time")
    accel_filter_s: float = key(
        0.0, lo=0.0, hi=1.0, doc="low-pass on the acceleration from pose velocities; 0 = none"
    )
    extrapolation_margin: float = key(
        0.25, lo=0.0, hi=10.0, doc="inputs beyond the training range by this share: network unused"
    )


@dataclass(frozen=True)
class Config:
    vehicle: VehicleConfig = key(factory=VehicleConfig)
    camera: CameraConfig = key(factory=CameraConfig)
    mount: MountConfig = key(factory=MountConfig)
    load: LoadConfig = key(factory=LoadConfig)
    detect: DetectConfig = key(factory=DetectConfig)
    control: ControlConfig = key(factory=ControlConfig)
    capture: CaptureConfig = key(factory=CaptureConfig)
    bus: BusConfig = key(factory=BusConfig)
    fc: FcConfig = key(factory=FcConfig)
    blackbox: BlackboxConfig = key(factory=BlackboxConfig)
    sim: SimConfig = key(factory=SimConfig)
    security: SecurityConfig = key(factory=SecurityConfig)
    estimate: EstimateConfig = key(factory=EstimateConfig)


# --------------------------------------------------------------------------- loading


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_range(path: str, value: Any, meta: Mapping[str, Any]) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is None and hi is None) or value is None:
        return
    values = value if isinstance(value, list) else [value]
    for v in values:
        if isinstance(v, list):
            continue
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ConfigError(f"{path} must be in {lo}..{hi}, got {value!r}")


def _coerce(path: str, tp: Any, value: Any, meta: Mapping[str, Any]) -> Any:
    """Check ``value`` against the annotation ``tp``; ints are accepted for floats."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if value is None:
            value = {}
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path} must be a mapping, got {value!r}")
        return from_dict(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false, got {value!r}")
        return value
    if tp is int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{path} must be an integer, got {value!r}")
        return value
    if tp is float:
        if not _is_number(value):
            raise ConfigError(f"{path} must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be a string, got {value!r}")
        return value
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path} must be a list, got {value!r}")
        length = meta.get("length")
        if isinstance(length, int) and len(value) != length:
            raise ConfigError(f"{path} must have {length} elements, got {value!r}")
        if isinstance(length, tuple) and not length[0] <= len(value) <= length[1]:
            raise ConfigError(f"{path} must have {length[0]}..{length[1]} elements, got {value!r}")
        return [_coerce(f"{path}[{i}]", item_tp, v, {}) for i, v in enumerate(value)]
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(path, args[0], value, meta)
    raise TypeError(f"unsupported config type {tp!r} at {path}")


def from_dict(cls: type, data: Mapping[str, Any], path: str = "") -> Any:
    """Build the dataclass ``cls`` from a mapping, rejecting unknown keys by name."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in data:
        if name not in fields:
            where = f"{path}.{name}" if path else str(name)
            allowed = ", ".join(sorted(fields))
            raise ConfigError(f"unknown config key {where!r} (allowed here: {allowed})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            continue
        where = f"{path}.{name}" if path else name
        if f.metadata.get("auto") and _is_number(data[name]) and data[name] == 0:
            raise ConfigError(
                f"{where}: 0 no longer means auto; write null for auto, or a value in "
                f"{f.metadata['lo']}..{f.metadata['hi']}"
            )
        value = _coerce(where, hints[name], data[name], f.metadata)
        choices = f.metadata.get("choices")
        if choices is not None and value not in choices:
            raise ConfigError(
                f"{where} must be one of {', '.join(map(str, choices))}, got {value!r}"
            )
        _check_range(where, value, f.metadata)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path or 'config'}: {exc}") from exc


def to_dict(obj: Any) -> Any:
    """The plain-data form of a config (or section), suitable for YAML or JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list):
        return [to_dict(v) for v in obj]
    return obj


def replace_section(config: Config, section: str, data: Mapping[str, Any]) -> Config:
    """A copy of ``config`` with one section replaced by ``data`` merged over its current
    values; raises :class:`ConfigError` without changing anything when ``data`` is bad."""
    current = getattr(config, section)
    merged = {**to_dict(current), **dict(data)}
    new = from_dict(type(current), merged, section)
    return dataclasses.replace(config, **{section: new})


# YAML 1.1 (PyYAML) reads ``2e-2`` and ``1e3`` as strings: its float pattern wants a dot.
# A config is numbers written by people, so take YAML 1.2's float forms as well.
_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class _ConfigLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats and duplicated keys refused."""


_ConfigLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:float"]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def _mapping_no_duplicates(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        k = loader.construct_object(key_node)
        if k in seen:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"key {k!r} appears twice (first on line {seen[k] + 1}); the second would win",
                key_node.start_mark,
            )
        seen[k] = key_node.start_mark.line
    return loader.construct_mapping(node)


_ConfigLoader.add_constructor("tag:yaml.org,2002:map", _mapping_no_duplicates)


def parse_yaml(text: str, name: str) -> Any:
    """``text`` as YAML; a syntax error becomes one :class:`ConfigError` line,
    ``NAME:LINE:COLUMN: problem``."""
    try:
        return yaml.load(text, Loader=_ConfigLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{name}:{mark.line + 1}:{mark.column + 1}" if mark is not None else name
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        context = getattr(exc, "context", None)
        detail = f"{problem} ({context})" if context and context != problem else problem
        raise ConfigError(f"{where}: not valid YAML: {detail}") from exc


def read_text_file(path: str | Path, what: str = "config") -> str:
    """A UTF-8 text file's contents; unreadable or not text -> one-line :class:`ConfigError`."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {p} is a folder, not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror or exc}") from exc
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a UTF-8 byte-order mark, as some editors write
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        hint = " (UTF-16? save it as UTF-8)" if data[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise ConfigError(
            f"{what} {p} is not UTF-8 text (byte {exc.start}: {data[exc.start]:#04x}){hint}"
        ) from exc


def load_config(path: str | Path | None) -> Config:
    """Read a vehicle config file; ``None`` gives the built-in defaults (the simulator)."""
    if path is None:
        return Config()
    p = Path(path)
    data = parse_yaml(read_text_file(p), str(p))
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{p}: the top level must be a mapping of sections, got {type(data).__name__}"
        )
    try:
        return typing.cast(Config, from_dict(Config, data))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from exc


def describe(cls: type = Config, prefix: str = "") -> list[tuple[str, Any, str]]:
    """Every key as ``(dotted.name, default, doc)``, for documentation and ``--help``."""
    rows: list[tuple[str, Any, str]] = []
    instance = cls()
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name}"
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            rows.extend(describe(type(value), name + "."))
        else:
            rows.append((name, value, f.metadata.get("doc", "")))
    return rows
