"""The flight-controller settings loadcam depends on, read over MSP, and the fix for each.

loadcam flies Betaflight in ANGLE mode through MSP_SET_RAW_RC, so five firmware settings
must agree with its config (docs/fc-setup.md):

=====================  ===============================================  =====================
setting                MSP message (Betaflight ``src/main/msp/msp.c``)   must be
=====================  ===============================================  =====================
receiver               MSP_FEATURE_CONFIG (36): u32 feature bits;       ``RX_MSP`` (bit 14)
                       the receiver is the RX_* bit that is set
ANGLE on a driven AUX  MSP_MODE_RANGES (34): 4 bytes per slot:          a range on
                       permanent box id (ARM 0, ANGLE 1), AUX index,    ``control.arm_channel``
                       start step, end step; µs = 900 + 25 * step       holding ``arm_us``
angle_limit            MSP_PID_ADVANCED (94): u8 at byte 17             ``control.max_angle_deg``
rates                  MSP_RC_TUNING (111): rc rates, expos, rates,     linear; yaw full stick
                       rates_type at byte 22 (API 1.43+)                = ``max_yaw_rate_deg_s``
serial_update_rate_hz  MSP2_CLI_SETTING (0x3010, API 1.48+): the name,  >= 2 commands per
                       NUL-padded (below)                               control cycle
=====================  ===============================================  =====================

Why each matters: without ANGLE active Betaflight flies in rate (acro) mode and loadcam's
sticks are rotation rates, not angles. In ANGLE mode full stick is ``angle_limit``, and the
angle target follows the *shape* of the roll/pitch rates curve (``pid.c``:
``angle_limit * setpoint / max_rate``), so the curve must be linear for loadcam's linear
stick mapping; yaw is a rate from the yaw curve. The serial task answers one MSP command
per run (``msp_serial.c``), and each control cycle needs two (SET_RAW_RC, ATTITUDE).

MSP2_CLI_SETTING quirk (2026.12.0-alpha, measured): the reply is written into a buffer as
long as the request, so asking for ``serial_update_rate_hz`` alone is refused; padding the
request with NULs after the name (the firmware stops the name at the NUL) leaves room for
``serial_update_rate_hz = 1000``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

from loadcam.msp.errors import MspDecodeError
from loadcam.msp.messages import Cmd
from loadcam.msp.replies import ReplyReader

FEATURE_CONFIG = Cmd.FEATURE_CONFIG
MODE_RANGES = Cmd.MODE_RANGES
PID_ADVANCED = Cmd.PID_ADVANCED
RC_TUNING = Cmd.RC_TUNING
CLI_SETTING = Cmd.CLI_SETTING

RECEIVER_FEATURES = {  # Betaflight src/main/config/feature.h
    0: "RX_PPM",
    1: "RX_UDP",
    3: "RX_SERIAL",
    13: "RX_PARALLEL_PWM",
    14: "RX_MSP",
    25: "RX_SPI",
}
BOX_ARM, BOX_ANGLE = 0, 1  # permanent box ids (fc/rc_modes.h / msp_box.c)
RATES_TYPES = ("BETAFLIGHT", "RACEFLIGHT", "KISS", "ACTUAL", "QUICK")
CLI_PAD = 24  # NULs after the name: room for " = <value>" in the reply


@dataclass(frozen=True)
class ModeRange:
    box_id: int
    aux_index: int  # 0 = AUX1 = RC channel 5
    start_us: int
    end_us: int

    @property
    def channel(self) -> int:
        return self.aux_index + 5

    def holds(self, us: float) -> bool:
        return self.start_us <= us < self.end_us or (us == self.end_us == 2100)


def decode_features(payload: bytes) -> int:
    if len(payload) < 4:
        raise ValueError(f"MSP_FEATURE_CONFIG needs 4 bytes, got {len(payload)}")
    return int(struct.unpack_from("<I", payload, 0)[0])


def receiver_of(features: int) -> str:
    on = [name for bit, name in RECEIVER_FEATURES.items() if features >> bit & 1]
    return "+".join(on) if on else "none"


def decode_mode_ranges(payload: bytes) -> list[ModeRange]:
    """The configured (start < end) ranges; unused slots are skipped."""
    out = []
    for i in range(0, len(payload) - 3, 4):
        box, aux, start, end = payload[i : i + 4]
        if start < end:
            out.append(ModeRange(box, aux, 900 + 25 * start, 900 + 25 * end))
    return out


def decode_angle_limit(payload: bytes) -> int:
    if len(payload) < 18:
        raise ValueError(f"MSP_PID_ADVANCED needs 18 bytes for angle_limit, got {len(payload)}")
    return payload[17]


@dataclass(frozen=True)
class Rates:
    rates_type: str
    rc_rate: tuple[int, int, int]  # roll, pitch, yaw (firmware units)
    expo: tuple[int, int, int]
    rate: tuple[int, int, int]

    def full_stick_deg_s(self, axis: int) -> float | None:
        """Rate at full stick (Betaflight ``fc/rc.c``), None for a type not modelled."""
        rc, ex, r = self.rc_rate[axis], self.expo[axis], self.rate[axis]
        del ex  # expo shapes the curve, not its end point
        if self.rates_type == "ACTUAL":
            return float(max(rc * 10, r * 10))
        if self.rates_type == "BETAFLIGHT":
            rcf = rc / 100.0
            if rcf > 2.0:
                rcf += 14.54 * (rcf - 2.0)
            return 200.0 * rcf / max(0.01, 1.0 - r / 100.0)
        if self.rates_type == "QUICK":
            return float(max(r * 10, rc * 2))
        return None

    def linear(self, axis: int) -> bool | None:
        """Whether stick -> rate is a straight line (None: type not modelled)."""
        rc, ex, r = self.rc_rate[axis], self.expo[axis], self.rate[axis]
        if self.rates_type == "ACTUAL":
            return ex == 0 and r * 10 <= rc * 10
        if self.rates_type == "BETAFLIGHT":
            return ex == 0 and r == 0
        if self.rates_type == "QUICK":
            return ex == 0 and r * 10 <= rc * 2
        return None


def decode_rc_tuning(payload: bytes) -> Rates:
    if len(payload) < 14:
        raise ValueError(f"MSP_RC_TUNING needs 14 bytes, got {len(payload)}")
    p = payload
    kind = RATES_TYPES[p[22]] if len(p) > 22 and p[22] < len(RATES_TYPES) else "BETAFLIGHT"
    return Rates(kind, (p[0], p[12], p[11]), (p[1], p[13], p[10]), (p[2], p[3], p[4]))


def cli_setting_request(name: str) -> bytes:
    return name.encode("ascii") + bytes(CLI_PAD)


def parse_cli_setting(name: str, payload: bytes) -> str:
    """``serial_update_rate_hz = 1000`` -> ``1000``."""
    text = payload.split(b"\0", 1)[0].decode("ascii", "replace").strip(_BLANKS)
    key, sep, value = text.partition("=")
    if not sep or key.strip(_BLANKS) != name or not value.strip(_BLANKS):
        raise ValueError(f"MSP2_CLI_SETTING {name}: unexpected answer {text!r}")
    return value.strip(_BLANKS)


_BLANKS = " \t\r\n"  # what the CLI prints around a value (str.strip() would take more)


def parse_cli_int(name: str, payload: bytes) -> int:
    """An integer setting's value; anything but digits is an unexpected answer."""
    value = parse_cli_setting(name, payload)
    if not value.isascii() or not value.isdigit():
        raise ValueError(f"MSP2_CLI_SETTING {name}: {value!r} is not a whole number")
    return int(value)


SETTING_COMMANDS = {  # settings key -> the MSP message that carries it (its name in problems)
    "features": "MSP_FEATURE_CONFIG",
    "mode_ranges": "MSP_MODE_RANGES",
    "angle_limit_deg": "MSP_PID_ADVANCED",
    "rates": "MSP_RC_TUNING",
    "serial_update_rate_hz": "MSP2_CLI_SETTING serial_update_rate_hz",
}
CLI_SETTING_API = (1, 48)  # the first MSP API with MSP2_CLI_SETTING


def read_settings(client: Any, reader: ReplyReader | None = None) -> dict[str, Any]:
    """Every setting this module knows, read from a connected :class:`MspClient`; a value
    the firmware refuses, sends in a layout this module cannot read, or does not send is
    None with a one-line ``<key>_error`` (and ``<key>_refused`` for an MSP error reply);
    ``reader`` collects and counts those odd replies."""
    read = reader if reader is not None else ReplyReader()
    out: dict[str, Any] = {"api": client.known_api()}

    def ask(key: str, command: int, decode: Any, payload: bytes = b"") -> None:
        name = SETTING_COMMANDS[key]

        def fetch() -> Any:
            raw = client.request(command, payload)
            try:
                return decode(raw)
            except (ValueError, IndexError) as exc:
                raise MspDecodeError(f"{name}: {exc}") from None

        before = len(read.problems)
        out[key] = read.get(name, fetch)
        if len(read.problems) > before:
            out[f"{key}_error"] = read.problems[-1]
            out[f"{key}_refused"] = name in read.refused

    ask("features", FEATURE_CONFIG, decode_features)
    ask("mode_ranges", MODE_RANGES, decode_mode_ranges)
    ask("angle_limit_deg", PID_ADVANCED, decode_angle_limit)
    ask("rates", RC_TUNING, decode_rc_tuning)
    version = client.version
    client.version = 2  # a v2 command
    try:
        ask(
            "serial_update_rate_hz",
            CLI_SETTING,
            lambda p: parse_cli_int("serial_update_rate_hz", p),
            cli_setting_request("serial_update_rate_hz"),
        )
    finally:
        client.version = version
    api = out["api"]
    if out.get("serial_update_rate_hz_refused") and api is not None and api < CLI_SETTING_API:
        read.excuse_refusal(SETTING_COMMANDS["serial_update_rate_hz"])  # came with API 1.48
    return out


def _not_read(settings: dict[str, Any], key: str, check: str) -> tuple[str, str, str, str]:
    """A setting that could not be read: FAIL (the check cannot pass on a reply loadcam
    cannot read), with the one-line reason."""
    return (
        check,
        "FAIL",
        f"not read: {settings.get(f'{key}_error')}",
        "check it in the configurator/CLI (docs/fc-setup.md §2c); the FC's reply was odd",
    )


def problems(settings: dict[str, Any], cfg: Any) -> list[tuple[str, str, str, str]]:
    """``(check, level, found, fix)`` for each setting: level OK, WARN or FAIL."""
    c = cfg.control
    res: list[tuple[str, str, str, str]] = []
    feats = settings.get("features")
    if feats is None:
        res.append(_not_read(settings, "features", "receiver mode"))
    else:
        rx = receiver_of(feats)
        if rx == "RX_MSP":
            res.append(("receiver mode", "OK", "MSP (feature RX_MSP)", ""))
        else:
            res.append(
                (
                    "receiver mode",
                    "FAIL",
                    f"the receiver is {rx}: SET_RAW_RC is ignored",
                    "CLI: feature -" + rx.split("+")[0] + "; feature RX_MSP; save"
                    if rx != "none"
                    else "CLI: feature RX_MSP; save",
                )
            )
    ranges = settings.get("mode_ranges")
    ch = c.arm_channel
    if ranges is None:
        res.append(_not_read(settings, "mode_ranges", "angle mode"))
    else:
        angle = [r for r in ranges if r.box_id == BOX_ANGLE]
        driven = [r for r in angle if r.channel == ch and r.holds(c.arm_us)]
        fix = f"CLI: aux 1 1 {ch - 5} 900 2100 0 0; save (ANGLE on AUX{ch - 4}, the channel loadcam sends)"
        if driven:
            r = driven[0]
            res.append(
                ("angle mode", "OK", f"ANGLE on channel {ch} {r.start_us}..{r.end_us} µs", "")
            )
        elif angle:
            where = ", ".join(f"channel {r.channel} {r.start_us}..{r.end_us} µs" for r in angle)
            res.append(
                (
                    "angle mode",
                    "FAIL",
                    f"ANGLE is on {where}, which loadcam does not drive to it: the FC flies in rate mode",
                    fix,
                )
            )
        else:
            res.append(
                ("angle mode", "FAIL", "no ANGLE mode range: the FC flies in rate (acro) mode", fix)
            )
        arm = [r for r in ranges if r.box_id == BOX_ARM]
        if not any(r.channel == ch and r.holds(c.arm_us) and not r.holds(c.disarm_us) for r in arm):
            res.append(
                (
                    "arm switch",
                    "FAIL",
                    f"no ARM range on channel {ch} holding {c.arm_us:g} µs and not {c.disarm_us:g} µs",
                    f"CLI: aux 0 0 {ch - 5} 1700 2100 0 0; save",
                )
            )
    limit = settings.get("angle_limit_deg")
    if limit is None:
        res.append(_not_read(settings, "angle_limit_deg", "angle_limit"))
    elif abs(limit - c.max_angle_deg) > 0.5:
        res.append(
            (
                "angle_limit",
                "FAIL",
                f"angle_limit {limit}° but control.max_angle_deg {c.max_angle_deg:g}°: full stick "
                f"tilts {limit}°, the controller's angles are off by {limit / c.max_angle_deg:.2f}x",
                f"CLI: set angle_limit = {round(c.max_angle_deg)}; save (or control.max_angle_deg: {limit})",
            )
        )
    else:
        res.append(("angle_limit", "OK", f"{limit}° = control.max_angle_deg", ""))
    rates = settings.get("rates")
    if rates is None:
        res.append(_not_read(settings, "rates", "rates"))
    else:
        bad: list[str] = []
        rate_fix: list[str] = []
        yaw_v = round(c.max_yaw_rate_deg_s / 10)
        for axis, name in ((0, "roll"), (1, "pitch"), (2, "yaw")):
            if rates.linear(axis) is False:
                bad.append(f"{name} curve not linear")
        yaw = rates.full_stick_deg_s(2)
        yaw_off = yaw is not None and abs(yaw - c.max_yaw_rate_deg_s) > 0.05 * c.max_yaw_rate_deg_s
        if yaw_off:
            bad.append(
                f"yaw full stick {yaw:.0f} deg/s, control.max_yaw_rate_deg_s {c.max_yaw_rate_deg_s:g}"
            )
        if bad:  # ACTUAL rates in 10 deg/s: centre = max, no expo (linear)
            rate_fix.append("set rates_type = ACTUAL")
            for axis, name in ((0, "roll"), (1, "pitch")):
                v = max(rates.rate[axis], rates.rc_rate[axis], 20)
                rate_fix.append(
                    f"set {name}_expo = 0; set {name}_rc_rate = {v}; set {name}_srate = {v}"
                )
            rate_fix.append(f"set yaw_expo = 0; set yaw_rc_rate = {yaw_v}; set yaw_srate = {yaw_v}")
        if rates.linear(0) is None:
            res.append(
                (
                    "rates",
                    "WARN",
                    f"rates type {rates.rates_type} not checked",
                    "set rates_type = ACTUAL and linear rates (docs/fc-setup.md)",
                )
            )
        elif bad:
            res.append(
                (
                    "rates",
                    "FAIL",
                    f"{rates.rates_type}: {'; '.join(bad)}",
                    "CLI: " + "; ".join(rate_fix) + "; save",
                )
            )
        else:
            res.append(
                ("rates", "OK", f"{rates.rates_type}, linear, yaw full stick {yaw:.0f} deg/s", "")
            )
    rate = settings.get("serial_update_rate_hz")
    need = 2.0 * c.rate_hz
    api = tuple(settings.get("api") or ())
    old_api = bool(settings.get("serial_update_rate_hz_refused")) and () < api < CLI_SETTING_API
    api_text = ".".join(str(v) for v in api)
    if rate is None and not old_api:
        res.append(_not_read(settings, "serial_update_rate_hz", "msp rate"))
    elif rate is None:
        res.append(
            (
                "msp rate",
                "WARN",
                f"serial_update_rate_hz not readable over MSP before API {CLI_SETTING_API[0]}."
                f"{CLI_SETTING_API[1]} (this FC: {api_text})",
                f"check in the CLI: get serial_update_rate_hz (need >= {need:.0f}: one MSP "
                "command per serial-task run, two per control cycle)",
            )
        )
    elif rate < need:
        res.append(
            (
                "msp rate",
                "FAIL",
                f"serial_update_rate_hz {rate}: {rate} MSP commands/s, control needs {need:.0f} "
                f"(SET_RAW_RC + ATTITUDE at {c.rate_hz:g} Hz)",
                "CLI: set serial_update_rate_hz = 1000; save",
            )
        )
    else:
        res.append(("msp rate", "OK", f"serial_update_rate_hz {rate} >= {need:.0f}", ""))
    return res
