"""``loadcam doctor``: check a vehicle before it flies, one line per check.

    loadcam doctor --config /etc/loadcam/vehicle.yaml --fc serial:///dev/loadcam-fc?baud=115200 \\
        --source camera:/dev/loadcam-camera

Checks, in order: the config (loads, keys valid), the camera calibration (a pinhole model
with a real calibration whose principal point fits the image size), the camera (opens, a
frame arrives, its size matches ``camera.image_size``), the flight-controller link (answers
MSP, variant and version, arming-disable reasons, attitude, whether SET_RAW_RC reaches it —
i.e. the receiver is MSP — and in which channel order), the Zenoh endpoints (the local bus
can listen, connect endpoints answer, the ground gateway's key files are there).

Each line is ``OK``, ``WARN`` or ``FAIL``, what was found and, when not OK, how to fix it.
Exit 2 when the config does not load, 1 when any other check FAILs, else 0. ``--json`` prints one JSON object instead.

The receiver probe sends SET_RAW_RC for ~0.3 s with throttle at its minimum and every AUX
channel low (disarmed) and small, distinct stick offsets, then reads MSP_RC back; it is
skipped when the FC reports it is armed.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from loadcam.bus.security import KeySet, SecurityError, gateway_data
from loadcam.bus.session import BusError, build_config
from loadcam.capture import open_source
from loadcam.capture.base import SourceError
from loadcam.config import (
    CameraConfig,
    Config,
    ConfigError,
    load_config,
    parse_yaml,
    read_text_file,
)
from loadcam.errors import CliError
from loadcam.msp import (
    MspClient,
    MspError,
    RcCommand,
    attitude_from_msp,
    fcsettings,
    parse_url,
)
from loadcam.msp.messages import firmware_name
from loadcam.msp.replies import ReplyReader

LEVELS = ("OK", "WARN", "FAIL")
# Stick values of the receiver probe: distinct, so a permuted channel order is recognisable;
# a few µs from centre, throttle at minimum, AUX low: harmless on a disarmed FC.
PROBE_RC_US = (1511, 1489, 1522, 1000)
PROBE_S = 0.8  # Betaflight clears RXLOSS ~0.5 s after valid RC starts (measured, SITL)
PROBE_HZ = 50.0
LEVEL_LIMIT_DEG = 25.0
FC_REPLY_FIX = (
    "the FC answered in a layout loadcam cannot read: check the firmware version "
    "(docs/fc-setup.md), the baud rate and the cable"
)

# How to clear each Betaflight arming-disable flag (names from loadcam.msp.messages).
ARMING_FIXES: dict[str, str] = {
    "NOGYRO": "the gyro is not detected: check the FC hardware/target",
    "FAILSAFE": "the FC is in failsafe: RC frames must keep coming (receiver = MSP and loadcam control running)",
    "RXLOSS": "no RC: run loadcam control (it streams SET_RAW_RC) and set the receiver to MSP",
    "NOT_DISARMED": "the arm switch is on: switch it off",
    "BOXFAILSAFE": "the failsafe switch is on",
    "RUNAWAY": "runaway takeoff prevention tripped: disarm and re-arm",
    "CRASH": "crash detected: disarm and re-arm",
    "THROTTLE": "throttle is not low",
    "ANGLE": f"the vehicle is not level (> {LEVEL_LIMIT_DEG:.0f}°): set it down flat "
    "(on a SITL: no FDM packets yet, so the accelerometer never updated)",
    "BOOTGRACE": "wait a few seconds after boot",
    "NOPREARM": "the PREARM switch is required and off",
    "LOAD": "the FC's CPU load is too high: lower the loop rates",
    "CALIB": "sensors are calibrating: keep the vehicle still",
    "CLI": "the Betaflight CLI is open: close the configurator",
    "CMS": "the on-screen menu is open",
    "MSP": "an MSP-controlled mode forbids arming (check msp_override_channels_mask)",
    "PARALYZE": "the PARALYZE mode was activated: power-cycle the FC",
    "GPS": "GPS rescue needs a fix",
    "REBOOT_REQD": "reboot the FC to apply its settings",
    "NO_ACC_CAL": "calibrate the accelerometer (configurator Setup tab)",
    "MOTOR_PROTO": "set a motor protocol (configurator Motors tab)",
    "ARMSWITCH": "the arm switch was on while arming was blocked: cycle it off",
    "ARM_SWITCH": "the arm switch was on while arming was blocked: cycle it off",
    "FLIP_SWITCH": "the crash-flip switch is on",
    "ALT_HOLD_SW": "the altitude-hold switch is on",
    "POS_HOLD_SW": "the position-hold switch is on",
    "AUTOPILOT_SW": "an autopilot mode switch is on",
}
# Flags that only say "no RC yet" before loadcam control streams RC: expected while idle.
# The ARM-switch flag is ARMSWITCH up to Betaflight 4.5 and ARM_SWITCH since 2025.12.
IDLE_FLAGS = frozenset(
    {"RXLOSS", "FAILSAFE", "BOOTGRACE", "ARMSWITCH", "ARM_SWITCH", "NOT_DISARMED", "NOPREARM"}
)


@dataclass(frozen=True)
class Check:
    name: str
    level: str
    message: str
    fix: str = ""

    def line(self) -> str:
        tail = f" — fix: {self.fix}" if self.fix and self.level != "OK" else ""
        return f"{self.level:<4}  {self.name:<12} {self.message}{tail}"


def _ok(name: str, message: str) -> Check:
    return Check(name, "OK", message)


def _warn(name: str, message: str, fix: str = "") -> Check:
    return Check(name, "WARN", message, fix)


def _fail(name: str, message: str, fix: str = "") -> Check:
    return Check(name, "FAIL", message, fix)


# --------------------------------------------------------------------------- config


def check_config(path: str | None) -> tuple[Check, Config | None]:
    if path is None:
        return _warn(
            "config", "no --config: checking the built-in defaults", "pass --config FILE"
        ), Config()
    try:
        parse_yaml(read_text_file(path), path)
    except ConfigError as exc:
        return _fail("config", str(exc), "pass a readable UTF-8 YAML file to --config"), None
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        return _fail(
            "config",
            str(exc),
            "edit the key named above (config/reference.yaml lists every key)",
        ), None
    return _ok("config", f"{path} loads (vehicle {cfg.vehicle.id})"), cfg


def check_calibration(cam: CameraConfig) -> list[Check]:
    w, h = cam.image_size
    if cam.model == "fov_linear":
        return [
            _warn(
                "calibration",
                f"fov_linear model (thesis comparison, diagonal FOV {cam.diagonal_fov_deg}°): no lens distortion",
                "calibrate: loadcam calibrate --images DIR --board 9x6 --square-m S --config FILE --out FILE",
            )
        ]
    k = cam.camera_matrix
    fx, fy, cx, cy = k[0][0], k[1][1], k[0][2], k[1][2]
    out: list[Check] = []
    default = CameraConfig()
    if k == default.camera_matrix and all(d == 0 for d in cam.dist_coeffs):
        out.append(
            _warn(
                "calibration",
                "camera_matrix is the built-in default and dist_coeffs are zero: not calibrated",
                "loadcam calibrate --images DIR --board 9x6 --square-m S --config FILE --out FILE",
            )
        )
    if not (0 < cx < w and 0 < cy < h):
        out.append(
            _fail(
                "calibration",
                f"principal point ({cx:.1f}, {cy:.1f}) lies outside the {w}x{h} image",
                "camera.image_size does not match the calibration: recalibrate at the capture size",
            )
        )
    elif abs(cx - (w - 1) / 2) > 0.15 * w or abs(cy - (h - 1) / 2) > 0.15 * h:
        out.append(
            _warn(
                "calibration",
                f"principal point ({cx:.1f}, {cy:.1f}) is far from the centre of {w}x{h}",
                "was it calibrated at another resolution? recalibrate at camera.image_size",
            )
        )
    hfov = math.degrees(2 * math.atan(w / (2 * fx)))
    if not 20.0 <= hfov <= 170.0 or not 0.8 < fx / fy < 1.25:
        out.append(
            _warn(
                "calibration",
                f"fx {fx:.1f}, fy {fy:.1f} give a {hfov:.0f}° horizontal FOV at {w} px: implausible",
                "recalibrate (check --square-m and --board)",
            )
        )
    if abs(cam.dist_coeffs[0]) > 2.0:
        out.append(
            _warn(
                "calibration",
                f"k1 = {cam.dist_coeffs[0]} is extreme",
                "recalibrate with more views",
            )
        )
    if not out:
        out.append(
            _ok("calibration", f"pinhole {w}x{h}, fx {fx:.1f} fy {fy:.1f}, HFOV {hfov:.0f}°")
        )
    return out


# --------------------------------------------------------------------------- camera


def _first_frame(spec: str, cfg: Config, timeout_s: float) -> tuple[Any, str]:
    """The first frame of a source (or None) and the reason when there is none."""

    errors: list[str] = []
    try:
        source = open_source(spec, cfg, on_error=errors.append)
    except SourceError as exc:
        return None, str(exc)
    result: list[Any] = []

    def grab() -> None:
        for frame in source:
            result.append(frame)
            break

    t = threading.Thread(target=grab, daemon=True, name="doctor-camera")
    t.start()
    t.join(timeout_s)
    state = source.state
    source.close()
    t.join(1.0)
    if result:
        return result[0], ""
    why = errors[-1] if errors else (source.last_error or f"source state {state!r}")
    return None, f"no frame within {timeout_s:g} s ({why})"


def check_camera(spec: str | None, cfg: Config, timeout_s: float = 5.0) -> list[Check]:
    if spec is None:
        return [
            _warn(
                "camera", "not checked", "give --source camera:/dev/loadcam-camera (or frames:DIR)"
            )
        ]
    frame, why = _first_frame(spec, cfg, timeout_s)
    if frame is None:
        return [
            _fail(
                "camera",
                why if why.startswith(spec) else f"{spec}: {why}",
                "check the cable, the udev rule (ls -l /dev/loadcam-camera), the video group, "
                "that no other process holds it (systemctl stop loadcam-track)",
            )
        ]
    h, w = frame.image.shape[:2]
    want_w, want_h = cfg.camera.image_size
    out: list[Check] = []
    if (w, h) != (want_w, want_h):
        out.append(
            _fail(
                "camera",
                f"{spec}: frames are {w}x{h}, camera.image_size is {want_w}x{want_h}",
                f"set camera.image_size to [{w}, {h}] and recalibrate at that size, or make the camera deliver {want_w}x{want_h}",
            )
        )
    mean = float(frame.image.mean())
    if mean < 5.0 or mean > 250.0:
        out.append(
            _warn(
                "camera",
                f"{spec}: the frame is {'black' if mean < 5 else 'white'} (mean {mean:.0f})",
                "lens cap? exposure?",
            )
        )
    if not out:
        out.append(_ok("camera", f"{spec}: a {w}x{h} frame arrived (mean level {mean:.0f})"))
    return out


# --------------------------------------------------------------------------- flight controller


def _fc_rcmap(rcmap: str, sent: tuple[int, ...], seen: tuple[int, ...]) -> str:
    """The FC's channel map, from where our distinct probe values landed. Wire channel i
    carries our function ``rcmap[i]``; the FC reads it as function ``map[i]``. Internal order
    is roll (A), pitch (E), yaw (R), throttle (T)."""
    internal = "AERT"
    fc_map = ["?"] * 4
    for fc_function, value in zip(internal, seen):
        ours = internal[sent.index(value)]
        fc_map[rcmap.index(ours)] = fc_function
    return "".join(fc_map)


def _probe_receiver(client: Any, rcmap: str, read: ReplyReader) -> Check:

    roll, pitch, yaw, thr = PROBE_RC_US
    cmd = RcCommand(roll=roll, pitch=pitch, yaw=yaw, throttle=thr, aux=(1000, 1000, 1000, 1000))
    end = time.monotonic() + PROBE_S
    while time.monotonic() < end:
        if not read.call("MSP_SET_RAW_RC", lambda: client.set_raw_rc(cmd)):
            return _fail("receiver", f"SET_RAW_RC not acknowledged: {read.last}", FC_REPLY_FIX)
        time.sleep(1.0 / PROBE_HZ)
    rc = read.get("MSP_RC", client.rc)
    if rc is None:
        return _fail("receiver", f"MSP_RC not read: {read.last}", FC_REPLY_FIX)
    seen = tuple(rc.channels_us[:4])
    sent = (roll, pitch, yaw, thr)
    if seen == sent:
        return _ok(
            "receiver", f"SET_RAW_RC reaches the FC (receiver = MSP), channel order {rcmap} matches"
        )
    if sorted(seen) == sorted(sent):
        fc_map = _fc_rcmap(rcmap, sent, seen)
        return _fail(
            "receiver",
            f"SET_RAW_RC arrives in another channel order: sent roll/pitch/yaw/throttle {sent}, "
            f"the FC reads {seen}",
            f"set control.rcmap: {fc_map} (the FC's `map`; loadcam has {rcmap})",
        )
    return _fail(
        "receiver",
        f"the FC ignores SET_RAW_RC: sent {sent}, MSP_RC reads {seen}"
        + (" (no channels: the receiver is not MSP)" if not seen else ""),
        "set the receiver to MSP (Betaflight: Receiver tab 'MSP (control via MSP port)' / "
        "`set serialrx_provider`+`feature RX_MSP`; iNAV: `set receiver_type = MSP`), see docs/fc-setup.md",
    )


def _fc_settings(client: Any, cfg: Config, variant: str, read: ReplyReader) -> list[Check]:
    """Receiver mode, ANGLE on a driven AUX range, angle_limit, rates and the MSP rate
    against the config (loadcam/msp/fcsettings.py); Betaflight only."""
    if variant != "BTFL":
        return [_warn("fc settings", f"not checked on {variant} (Betaflight's MSP layouts only)")]
    found = fcsettings.read_settings(client, read)
    return [
        Check(name, level, msg, fix) for name, level, msg, fix in fcsettings.problems(found, cfg)
    ]


def _fc_link_line(url: str, variant: str, version: Any, api: Any) -> Check:
    line = f"{url}: {firmware_name(variant)} {version or '?'} ({variant}, MSP API {api})"
    if variant in ("BTFL", "INAV"):
        return _ok("fc link", line)
    return _warn(
        "fc link", line + ": not Betaflight or iNAV", "loadcam is tested against BTFL and INAV"
    )


def _attitude_check(att_msg: Any, read: ReplyReader) -> Check:
    if att_msg is None:
        return _fail("attitude", f"not read: {read.last}", FC_REPLY_FIX)
    att = attitude_from_msp(att_msg)
    tilt = max(abs(math.degrees(att.roll)), abs(math.degrees(att.pitch)))
    att_text = f"roll {math.degrees(att.roll):+.1f}° pitch {math.degrees(att.pitch):+.1f}° yaw {math.degrees(att.yaw):.0f}°"
    if tilt > LEVEL_LIMIT_DEG:
        return _warn(
            "attitude",
            f"{att_text}: tilted more than {LEVEL_LIMIT_DEG:.0f}°",
            "set the vehicle down level",
        )
    return _ok("attitude", att_text)


def _arming_check(status: Any) -> Check:
    names = status.arming_disable_names
    if status.armed:
        return _warn(
            "arming", "the FC is ARMED: the receiver probe is skipped", "disarm to run every check"
        )
    if names is None:
        return _warn("arming", "this firmware does not report arming-disable flags")
    blocking = [n for n in names if n not in IDLE_FLAGS]
    if blocking:
        return _fail(
            "arming",
            f"arming disabled by: {', '.join(names)}",
            "; ".join(f"{n}: {ARMING_FIXES.get(n, 'see Betaflight docs')}" for n in blocking),
        )
    idle = f" (while no RC is streamed: {', '.join(names)})" if names else ""
    return _ok("arming", f"nothing but the RC link blocks arming{idle}")


def check_fc(url: str, cfg: Config, timeout_s: float = 1.0) -> list[Check]:
    """The flight-controller checks. Every reply the FC refuses, sends too short, or that
    the parser drops fails the check that needed it with the reason, and is counted in a
    last ``fc replies`` FAIL line (loadcam/msp/replies.py)."""
    try:
        parse_url(url)
    except MspError as exc:
        return [_fail("fc link", str(exc), "fix --fc / fc.url")]
    try:
        client = MspClient(url, timeout_s=timeout_s / 3, retries=2, rcmap=cfg.control.rcmap)
    except MspError as exc:
        return [_fail("fc link", f"{url}: {exc}", "check the URL")]
    out: list[Check] = []
    read = ReplyReader()
    try:
        if client.link_state != "up":
            return [
                _fail(
                    "fc link",
                    f"cannot open {url}: {client.last_error}",
                    "check the cable and udev rule (ls -l /dev/loadcam-fc), the dialout group, "
                    "and that nothing else owns the port (systemctl stop loadcam-control)",
                )
            ]
        try:
            api = client.api_version()
        except MspError as exc:
            return [
                _fail(
                    "fc link",
                    f"{url} opened but the FC does not answer MSP_API_VERSION: {exc}",
                    "wrong baud rate, or MSP is not enabled on that UART (Betaflight Ports tab)",
                )
            ]
        variant_msg = read.get("MSP_FC_VARIANT", client.fc_variant)
        variant = variant_msg.identifier if variant_msg is not None else "?"
        out.append(_fc_link_line(url, variant, read.get("MSP_FC_VERSION", client.fc_version), api))
        out.append(_attitude_check(read.get("MSP_ATTITUDE", client.attitude), read))
        status = read.get("MSP_STATUS", client.status)
        if status is None:
            out.append(_fail("arming", f"MSP_STATUS not read: {read.last}", FC_REPLY_FIX))
        else:
            out.append(_arming_check(status))
            if status.armed:
                return out
        out.extend(_fc_settings(client, cfg, variant, read))
        out.append(_probe_receiver(client, cfg.control.rcmap, read))
        if status is not None and status.arming_disable_names is not None:
            again = read.get("MSP_STATUS", client.status)
            after = (again.arming_disable_names or []) if again is not None else []
            if "RXLOSS" in after and out[-1].level == "OK":
                out.append(
                    _warn(
                        "receiver",
                        "RXLOSS stayed set while RC was streamed",
                        "check msp_override_channels_mask / receiver mode",
                    )
                )
    except MspError as exc:
        out.append(
            _fail("fc link", f"{url}: link lost during the checks: {exc}", "check the cable")
        )
    finally:
        client.close()
        if read.problems:
            out.append(
                _fail("fc replies", f"{read.summary()}: {'; '.join(read.problems)}", FC_REPLY_FIX)
            )
    return out


# --------------------------------------------------------------------------- Zenoh


def _host_port(endpoint: str) -> tuple[str, int] | None:
    _, _, addr = endpoint.partition("/")
    addr = addr.split("#", 1)[0]
    host, sep, port = addr.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def _port_free(host: str, port: int) -> bool:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _loopback(host: str) -> bool:
    return host in ("127.0.0.1", "::1", "localhost") or host.startswith("127.")


def _listen_checks(ep: str, host: str, port: int) -> list[Check]:
    import zenoh

    out: list[Check] = []
    if not _loopback(host):
        out.append(
            _warn(
                "bus",
                f"the local bus listens on {ep}, beyond loopback, unauthenticated",
                "keep bus.listen on tcp/127.0.0.1:PORT; the ground uses the TLS gateway (docs/security.md)",
            )
        )
    if port == 0 or _port_free(host, port):
        conf = zenoh.Config()
        conf.insert_json5("listen/endpoints", json.dumps([ep]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        try:
            zenoh.open(conf).close()
            out.append(_ok("bus", f"can listen on {ep}"))
        except zenoh.ZError as exc:
            out.append(
                _fail(
                    "bus",
                    f"cannot listen on {ep}: {str(exc).splitlines()[0][:160]}",
                    "fix bus.listen",
                )
            )
    else:
        out.append(
            _warn(
                "bus",
                f"{ep} is in use (a running loadcam track/control holds it; processes share it)",
                "fine if loadcam is running; else find the owner: ss -ltnp | grep :" + str(port),
            )
        )
    return out


def _connect_checks(ep: str, host: str, port: int) -> list[Check]:
    if not ep.startswith(("tcp/", "tls/")):  # both run over TCP: is anyone listening?
        return []
    try:
        with socket.create_connection((host, port), timeout=1.0):
            pass
        return [_ok("bus", f"{ep} accepts TCP connections")]
    except OSError as exc:
        return [
            _warn(
                "bus",
                f"{ep} does not answer yet ({exc.strerror or exc})",
                "start order never matters: it is retried",
            )
        ]


def check_bus(cfg: Config) -> list[Check]:

    out: list[Check] = []
    try:
        build_config(cfg.bus)
    except BusError as exc:
        out.append(_fail("bus", str(exc), "fix bus.zenoh_config or the endpoints"))
    else:
        if cfg.bus.zenoh_config:
            out.append(_ok("bus", f"Zenoh config {cfg.bus.zenoh_config} loads"))
    for role, endpoints, checks in (
        ("listen", cfg.bus.listen, _listen_checks),
        ("connect", cfg.bus.connect, _connect_checks),
    ):
        for ep in endpoints:
            hp = _host_port(ep)
            if hp is None:
                out.append(
                    _fail(
                        "bus", f"{role} endpoint {ep!r} is not PROTO/HOST:PORT", f"fix bus.{role}"
                    )
                )
            else:
                out.extend(checks(ep, *hp))
    out.extend(check_security(cfg))
    return out


def _cert_expiry_check(path: Path, name: str) -> Check | None:
    openssl = shutil.which("openssl")
    if openssl is None:
        return None
    month = 30 * 24 * 3600
    r = subprocess.run(
        [openssl, "x509", "-in", str(path), "-noout", "-checkend", str(month)],
        capture_output=True,
        timeout=10,
    )
    if r.returncode != 0:
        return _warn(
            "security",
            f"{name} expires within 30 days (or is unreadable)",
            "loadcam keys --force ...",
        )
    return None


def check_security(cfg: Config) -> list[Check]:

    sec = cfg.security
    if not sec.keys_dir:
        return [
            _warn(
                "security",
                "no ground gateway configured (security.keys_dir empty)",
                "docs/security.md",
            )
        ]
    try:
        gateway_data(cfg)
    except SecurityError as exc:
        return [
            _fail(
                "security",
                str(exc),
                "loadcam keys --out DIR --vehicle ID, then set security.keys_dir",
            )
        ]
    ks = KeySet(Path(sec.keys_dir), cfg.vehicle.id)
    out: list[Check] = []
    for path, name in ((ks.drone_cert, "drone certificate"), (ks.ca, "CA certificate")):
        c = _cert_expiry_check(path, name)
        if c is not None:
            out.append(c)
    hp = _host_port(sec.ground_listen)
    if hp is not None and hp[1] and not _port_free(*hp):
        out.append(
            _warn(
                "security",
                f"{sec.ground_listen} is in use (the gateway is running?)",
                "systemctl status loadcam-gateway",
            )
        )
    if not out:
        out.append(
            _ok(
                "security",
                f"gateway keys in {sec.keys_dir}, ground endpoint {sec.ground_listen} free",
            )
        )
    return out


# --------------------------------------------------------------------------- CLI


def run_checks(args: argparse.Namespace, emit: Callable[[Check], None]) -> list[Check]:
    checks: list[Check] = []

    def add(items: list[Check] | Check) -> None:
        for c in items if isinstance(items, list) else [items]:
            checks.append(c)
            emit(c)

    first, cfg = check_config(args.config)
    add(first)
    if cfg is None:
        return checks
    add(check_calibration(cfg.camera))
    add(check_camera(args.source, cfg, args.timeout * 5))
    url = args.fc or cfg.fc.url
    add(check_fc(url, cfg, args.timeout))
    add(check_bus(cfg))
    return checks


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", metavar="FILE", help="vehicle config to check (default: built-ins)"
    )
    parser.add_argument(
        "--fc", metavar="URL", help="flight-controller link (default: the config's fc.url)"
    )
    parser.add_argument(
        "--source", metavar="SRC", help="frame source to check: camera:N, frames:DIR, ..."
    )
    # The spelling of earlier releases, kept (hidden) for one release.
    parser.add_argument("--camera", dest="source", help=argparse.SUPPRESS)
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of lines"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="FC reply timeout; the camera gets 5x (default 1)",
    )


def run(args: argparse.Namespace) -> int:

    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise CliError(f"--timeout must be a positive number of seconds, got {args.timeout}")

    def emit(c: Check) -> None:
        if not args.json:
            print(c.line(), flush=True)

    checks = run_checks(args, emit)
    failed = [c for c in checks if c.level == "FAIL"]
    if args.json:
        print(json.dumps({"ok": not failed, "checks": [asdict(c) for c in checks]}))
    else:
        warned = sum(1 for c in checks if c.level == "WARN")
        print(f"doctor: {len(checks)} checks, {len(failed)} FAIL, {warned} WARN", flush=True)
    if any(c.name == "config" for c in failed):
        return 2  # bad input, as for every sub-command
    return 1 if failed else 0
