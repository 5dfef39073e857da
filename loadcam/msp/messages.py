"""Typed MSP messages: payload layouts and units exactly as the firmware sends them.

Layouts read from Betaflight ``src/main/msp/msp.c`` (``mspCommonProcessOutCommand``,
``mspFcProcessOutCommand``, ``mspProcessInCommand``) and iNAV ``src/main/fc/fc_msp.c``.
All multi-byte fields are little-endian. Every decoder accepts payloads longer than the
layout it knows (newer firmware appends fields) and rejects shorter ones with
:class:`MspDecodeError` naming the message and the sizes.

Raw fields keep the firmware's units in their names (``_decideg``, ``_cm``, ``_us``);
SI properties convert them once. The MSP edge of the attitude convention is here:
MSP_ATTITUDE roll is positive right side down, pitch positive nose **down** (Betaflight and
iNAV ``imu.c``: ``pitch = asin(-rMat[2][0])`` with the opposite sign of FRD pitch) and
heading 0..359 whole degrees clockwise from north; :func:`attitude_from_msp` converts to
loadcam's convention (rad, pitch positive nose up) and :func:`msp_from_attitude` back.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

from loadcam.msp.errors import MspDecodeError, MspValueError
from loadcam.msp.firmware import (
    LATEST_ARMING_FLAGS,
    RawImuUnits,
    arming_flag_names,
)
from loadcam.types import Attitude


class Cmd(enum.IntEnum):
    """MSP command numbers (Betaflight ``msp_protocol.h``)."""

    API_VERSION = 1
    FC_VARIANT = 2
    FC_VERSION = 3
    MODE_RANGES = 34
    FEATURE_CONFIG = 36
    PID_ADVANCED = 94
    STATUS = 101
    RAW_IMU = 102
    MOTOR = 104
    RC = 105
    RAW_GPS = 106
    ATTITUDE = 108
    ALTITUDE = 109
    ANALOG = 110
    RC_TUNING = 111
    STATUS_EX = 150
    SET_RAW_RC = 200
    MULTIPLE_MSP = 230
    CLI_SETTING = 0x3010  # MSP v2 (Betaflight msp_protocol_v2_common.h); named MSP2_...


def command_name(command: int) -> str:
    """``MSP_ATTITUDE`` for 108; ``MSP command 77`` for one this module does not know."""
    try:
        name = Cmd(command).name
    except ValueError:
        return f"MSP command {command}"
    return f"MSP2_{name}" if command > 255 else f"MSP_{name}"


# Arming-disable flag names follow the firmware release: see loadcam.msp.firmware. These
# module-level names are the newest table (Betaflight 2026.6.1 / API 1.48 and later).
ARMING_DISABLE_FLAG_NAMES: tuple[str, ...] = LATEST_ARMING_FLAGS
ARMING_DISABLE_BIT: dict[str, int] = {n: 1 << i for i, n in enumerate(ARMING_DISABLE_FLAG_NAMES)}


def arming_disable_names(
    flags: int, api: tuple[int, int] | None = None, count: int | None = None
) -> list[str]:
    """The names of the set bits, lowest (most severe) first, in the table of the firmware
    with MSP API ``api`` reporting ``count`` flags (see
    :func:`loadcam.msp.firmware.arming_flag_table`); unknown bits as ``BIT<n>``."""
    return arming_flag_names(flags, api, count)


def _need(name: str, payload: bytes, size: int) -> None:
    if len(payload) < size:
        raise MspDecodeError(f"{name} needs at least {size} bytes, got {len(payload)}")


def _check_range(name: str, value: int, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise MspValueError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")
    return value


# --------------------------------------------------------------------------- identity


@dataclass(frozen=True)
class ApiVersion:
    """MSP_API_VERSION (1): u8 MSP protocol version, u8 API major, u8 API minor."""

    COMMAND: ClassVar[int] = Cmd.API_VERSION
    protocol: int
    major: int
    minor: int

    def encode(self) -> bytes:
        return bytes((self.protocol, self.major, self.minor))

    @classmethod
    def decode(cls, payload: bytes) -> ApiVersion:
        _need("MSP_API_VERSION", payload, 3)
        return cls(payload[0], payload[1], payload[2])

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}"


@dataclass(frozen=True)
class FcVariant:
    """MSP_FC_VARIANT (2): four ASCII characters, e.g. ``BTFL``, ``INAV``."""

    COMMAND: ClassVar[int] = Cmd.FC_VARIANT
    identifier: str

    def encode(self) -> bytes:
        raw = self.identifier.encode("ascii", "replace")
        if len(raw) != 4:
            raise MspValueError(f"FC variant must be 4 ASCII characters, got {self.identifier!r}")
        return raw

    @classmethod
    def decode(cls, payload: bytes) -> FcVariant:
        _need("MSP_FC_VARIANT", payload, 4)
        return cls(payload[:4].decode("ascii", "replace"))


@dataclass(frozen=True)
class FcVersion:
    """MSP_FC_VERSION (3): u8 major, u8 minor, u8 patch; since Betaflight 2025.12 (API 1.47)
    the three bytes are the year since 2000, the month and the patch level, followed by the
    release name as a u8-length string (Betaflight ``msp.c`` ``case MSP_FC_VERSION``,
    ``FC_VERSION_STRING`` in ``build/version.h``: ``2026.12.0-alpha``; the HD-VTX port keeps
    the old 3-byte shape). iNAV and Betaflight up to 4.5 send the 3 bytes only.

    ``str()`` is the name a user recognises: the release string when sent, else
    ``major.minor.patch``, with a first byte of 25 or more read as a year (no Betaflight or
    iNAV release numbered itself 25 or higher before calendar versions)."""

    COMMAND: ClassVar[int] = Cmd.FC_VERSION
    major: int
    minor: int
    patch: int
    text: str | None = None

    def encode(self) -> bytes:
        out = bytes((self.major, self.minor, self.patch))
        if self.text is None:
            return out
        raw = self.text.encode("ascii")
        if len(raw) > 255:
            raise MspValueError(f"FC version text is at most 255 bytes, got {len(raw)}")
        return out + bytes((len(raw),)) + raw

    @classmethod
    def decode(cls, payload: bytes) -> FcVersion:
        _need("MSP_FC_VERSION", payload, 3)
        return cls(payload[0], payload[1], payload[2], _pstring(payload, 3))

    @property
    def numbers(self) -> str:
        """The three bytes as the firmware's release numbers: ``2026.12.0``, ``4.5.1``."""
        major = self.major + CALVER_BASE_YEAR if self.major >= CALVER_MIN_BYTE else self.major
        return f"{major}.{self.minor}.{self.patch}"

    def __str__(self) -> str:
        return self.text or self.numbers


CALVER_BASE_YEAR = 2000  # Betaflight build/version.h FC_CALVER_BASE_YEAR
CALVER_MIN_BYTE = 25  # 2025: the first calendar-versioned Betaflight release
FIRMWARE_NAMES = {"BTFL": "Betaflight", "INAV": "INAV", "CLFL": "Cleanflight", "EMUF": "EmuFlight"}


def firmware_name(variant: str | None) -> str:
    """``Betaflight`` for ``BTFL``; an unknown identifier as it is; ``?`` for none."""
    if variant is None:
        return "?"
    return FIRMWARE_NAMES.get(variant, variant)


def _pstring(payload: bytes, pos: int) -> str | None:
    """A u8-length-prefixed printable ASCII string at ``pos``, or None when there is none
    (the bytes end, run short of the length, or are not printable)."""
    if len(payload) <= pos:
        return None
    n = payload[pos]
    raw = bytes(payload[pos + 1 : pos + 1 + n])
    if n == 0 or len(raw) < n or not all(0x20 <= b < 0x7F for b in raw):
        return None
    return raw.decode("ascii")


# --------------------------------------------------------------------------- status

_STATUS_HEAD = struct.Struct("<HHHIB")  # cycle time, i2c errors, sensors, modes, profile


@dataclass(frozen=True)
class Status:
    """MSP_STATUS (101) and MSP_STATUS_EX (150).

    The first 11 bytes are common to MultiWii, iNAV and Betaflight: u16 cycle time µs, u16
    I2C errors, u16 sensor bits (acc, baro, mag, gps, rangefinder, gyro), u32 first 32
    flight-mode box bits, u8 PID profile. Betaflight appends u16 average system load %,
    two bytes (STATUS: u16 gyro cycle time; STATUS_EX: u8 PID profile count and u8 rate
    profile index), u8 N + N extra flight-mode bytes, u8 arming-disable flag count, u32
    arming-disable flags, u8 config state (bit 0 reboot required), and on newer versions
    u16 CPU temperature °C. Fields the firmware did not send are None.

    iNAV's MSP_STATUS is the 11 common bytes only (its arming flags are in MSP2_INAV_STATUS,
    and its MSP_STATUS_EX tail differs from Betaflight's), so ask iNAV for MSP_STATUS. Its
    sensor bits differ from bit 5 on (iNAV ``fc_msp_box.c`` ``packSensorStatus``: 5 optical
    flow, 6 pitot, 7 temperature, 15 hardware failure; Betaflight's 5 is the gyro).

    Bit 0 of ``flight_mode_flags`` is ARM on Betaflight (BOXARM is always the first active
    box that ``packFlightModeFlags`` serialises).

    ``api`` (not on the wire) is the MSP API version of the firmware that sent it, when the
    reader knows it (:meth:`MspClient.status` fills it in): the flag names follow it.
    """

    COMMAND: ClassVar[int] = Cmd.STATUS
    cycle_time_us: int
    i2c_errors: int
    sensors: int
    flight_mode_flags: int
    pid_profile: int
    system_load_pct: int | None = None
    arming_disable_count: int | None = None
    arming_disable_flags: int | None = None
    reboot_required: bool | None = None
    cpu_temp_c: int | None = None
    extra_mode_bytes: bytes = b""
    api: tuple[int, int] | None = None

    @property
    def armed(self) -> bool:
        return bool(self.flight_mode_flags & 1)

    @property
    def arming_disable_names(self) -> list[str] | None:
        """The firmware's names of the arming-disable flags; None when not sent."""
        if self.arming_disable_flags is None:
            return None
        return arming_flag_names(self.arming_disable_flags, self.api, self.arming_disable_count)

    def encode(self, ex: bool = False) -> bytes:
        out = bytearray(
            _STATUS_HEAD.pack(
                self.cycle_time_us,
                self.i2c_errors,
                self.sensors,
                self.flight_mode_flags & 0xFFFFFFFF,
                self.pid_profile,
            )
        )
        if self.system_load_pct is None:
            return bytes(out)
        out += struct.pack("<H", self.system_load_pct)
        out += bytes((3, 0)) if ex else struct.pack("<H", 0)
        out += bytes((len(self.extra_mode_bytes),)) + self.extra_mode_bytes
        count = (
            len(ARMING_DISABLE_FLAG_NAMES)
            if self.arming_disable_count is None
            else self.arming_disable_count
        )
        out += struct.pack(
            "<BIB", count, self.arming_disable_flags or 0, int(bool(self.reboot_required))
        )
        if self.cpu_temp_c is not None:
            out += struct.pack("<H", self.cpu_temp_c)
        return bytes(out)

    @classmethod
    def decode(cls, payload: bytes) -> Status:
        _need("MSP_STATUS", payload, _STATUS_HEAD.size)
        cycle, i2c, sensors, modes, profile = _STATUS_HEAD.unpack_from(payload, 0)
        base = cls(cycle, i2c, sensors, modes, profile)
        if len(payload) < 16:
            return base
        (load,) = struct.unpack_from("<H", payload, 11)
        n_extra = payload[15] & 0x0F
        pos = 16 + n_extra
        extra = bytes(payload[16:pos])
        if len(payload) < pos + 6:
            return cls(cycle, i2c, sensors, modes, profile, load, extra_mode_bytes=extra)
        count, flags, state = struct.unpack_from("<BIB", payload, pos)
        pos += 6
        temp = struct.unpack_from("<H", payload, pos)[0] if len(payload) >= pos + 2 else None
        return cls(
            cycle, i2c, sensors, modes, profile, load, count, flags, bool(state & 1), temp, extra
        )


# --------------------------------------------------------------------------- sensors


@dataclass(frozen=True)
class RawImu:
    """MSP_RAW_IMU (102): 9 × i16 in the firmware's raw units, board frame, x y z each:
    accelerometer, gyro, magnetometer. The units depend on the firmware
    (:func:`loadcam.msp.firmware.raw_imu_units`): Betaflight sends the gyro in sensor counts
    (2000/32768 deg/s each, not deg/s), the accelerometer at 512 per g before 4.5 and in the
    sensor's own counts since (e.g. 2048 or 256 per g). Use :meth:`gyro_deg_s` and
    :meth:`acc_g` with the units of the firmware that sent it."""

    COMMAND: ClassVar[int] = Cmd.RAW_IMU
    acc: tuple[int, int, int]
    gyro: tuple[int, int, int]
    mag: tuple[int, int, int]
    _S: ClassVar[struct.Struct] = struct.Struct("<9h")

    def gyro_deg_s(self, units: RawImuUnits) -> tuple[float, float, float]:
        k = units.gyro_deg_s_per_count
        return (self.gyro[0] * k, self.gyro[1] * k, self.gyro[2] * k)

    def acc_g(self, units: RawImuUnits) -> tuple[float, float, float]:
        """Specific force in g. With units that do not know the sensor's scale the vector is
        normalised to 1 g (only its direction is known: right at rest, not in flight)."""
        scale = units.acc_counts_per_g or math.hypot(*self.acc) or 1.0
        return (self.acc[0] / scale, self.acc[1] / scale, self.acc[2] / scale)

    def encode(self) -> bytes:
        return self._S.pack(*self.acc, *self.gyro, *self.mag)

    @classmethod
    def decode(cls, payload: bytes) -> RawImu:
        _need("MSP_RAW_IMU", payload, 18)
        v = cls._S.unpack_from(payload, 0)
        return cls((v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]))


@dataclass(frozen=True)
class Motor:
    """MSP_MOTOR (104): u16 per motor output (Betaflight sends 8; µs-equivalent values)."""

    COMMAND: ClassVar[int] = Cmd.MOTOR
    outputs: tuple[int, ...]

    def encode(self) -> bytes:
        return struct.pack(f"<{len(self.outputs)}H", *self.outputs)

    @classmethod
    def decode(cls, payload: bytes) -> Motor:
        n = len(payload) // 2
        return cls(struct.unpack_from(f"<{n}H", payload, 0))


@dataclass(frozen=True)
class Rc:
    """MSP_RC (105): u16 µs per channel, in the FC's internal order (Betaflight ``rcData``,
    already mapped through its rcmap): roll, pitch, yaw, throttle, aux1, aux2, …
    Betaflight's MSP receiver reads channels a SET_RAW_RC frame did not carry as 0."""

    COMMAND: ClassVar[int] = Cmd.RC
    channels_us: tuple[int, ...]

    @property
    def roll_us(self) -> int:
        return self.channels_us[0] if len(self.channels_us) > 0 else 0

    @property
    def pitch_us(self) -> int:
        return self.channels_us[1] if len(self.channels_us) > 1 else 0

    @property
    def yaw_us(self) -> int:
        return self.channels_us[2] if len(self.channels_us) > 2 else 0

    @property
    def throttle_us(self) -> int:
        return self.channels_us[3] if len(self.channels_us) > 3 else 0

    @property
    def aux_us(self) -> tuple[int, ...]:
        return self.channels_us[4:]

    def encode(self) -> bytes:
        return struct.pack(f"<{len(self.channels_us)}H", *self.channels_us)

    @classmethod
    def decode(cls, payload: bytes) -> Rc:
        n = len(payload) // 2
        return cls(struct.unpack_from(f"<{n}H", payload, 0))


@dataclass(frozen=True)
class RawGps:
    """MSP_RAW_GPS (106): u8 fix, u8 satellites, i32 lat and lon (1e-7 deg), u16 altitude
    (whole metres: Betaflight converts its cm value back to m for MSP), u16 ground speed
    cm/s, u16 ground course 0.1°, and on newer firmware u16 HDOP (0.01)."""

    COMMAND: ClassVar[int] = Cmd.RAW_GPS
    fix: int
    num_sat: int
    lat_e7: int
    lon_e7: int
    alt_m: int
    ground_speed_cm_s: int
    ground_course_decideg: int
    hdop_centi: int | None = None
    _S: ClassVar[struct.Struct] = struct.Struct("<BBiiHHH")

    @property
    def lat_deg(self) -> float:
        return self.lat_e7 * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.lon_e7 * 1e-7

    @property
    def ground_speed_m_s(self) -> float:
        return self.ground_speed_cm_s / 100.0

    @property
    def ground_course_rad(self) -> float:
        return math.radians(self.ground_course_decideg / 10.0)

    def encode(self) -> bytes:
        out = self._S.pack(
            self.fix,
            self.num_sat,
            self.lat_e7,
            self.lon_e7,
            self.alt_m,
            self.ground_speed_cm_s,
            self.ground_course_decideg,
        )
        if self.hdop_centi is not None:
            out += struct.pack("<H", self.hdop_centi)
        return out

    @classmethod
    def decode(cls, payload: bytes) -> RawGps:
        _need("MSP_RAW_GPS", payload, cls._S.size)
        v = cls._S.unpack_from(payload, 0)
        hdop = struct.unpack_from("<H", payload, 16)[0] if len(payload) >= 18 else None
        return cls(v[0], v[1], v[2], v[3], v[4], v[5], v[6], hdop)


@dataclass(frozen=True)
class MspAttitude:
    """MSP_ATTITUDE (108): i16 roll 0.1° (right side down +), i16 pitch 0.1° (**nose down
    +**), i16 heading whole degrees 0..359 clockwise from north. Use
    :func:`attitude_from_msp` to get loadcam's :class:`~loadcam.types.Attitude`."""

    COMMAND: ClassVar[int] = Cmd.ATTITUDE
    roll_decideg: int
    pitch_decideg: int
    heading_deg: int
    _S: ClassVar[struct.Struct] = struct.Struct("<hhh")

    def encode(self) -> bytes:
        return self._S.pack(self.roll_decideg, self.pitch_decideg, self.heading_deg)

    @classmethod
    def decode(cls, payload: bytes) -> MspAttitude:
        _need("MSP_ATTITUDE", payload, 6)
        return cls(*cls._S.unpack_from(payload, 0))


def _wrap_pi(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def attitude_from_msp(msg: MspAttitude) -> Attitude:
    """The one conversion from the MSP edge to loadcam's convention: rad, roll right side
    down +, pitch nose UP + (MSP's pitch sign flipped), yaw clockwise from north in [-pi, pi)."""
    return Attitude(
        roll=math.radians(msg.roll_decideg / 10.0),
        pitch=0.0 - math.radians(msg.pitch_decideg / 10.0),
        yaw=_wrap_pi(math.radians(msg.heading_deg)),
    )


def msp_from_attitude(att: Attitude) -> MspAttitude:
    """The inverse of :func:`attitude_from_msp` (for the simulated FC), rounded to the
    firmware's resolution: 0.1° roll and pitch, 1° heading in 0..359."""
    roll = round(math.degrees(att.roll) * 10.0)
    pitch = round(-math.degrees(att.pitch) * 10.0)
    heading = round(math.degrees(att.yaw)) % 360
    clamp = lambda v: max(-32768, min(32767, v))  # noqa: E731
    return MspAttitude(clamp(roll), clamp(pitch), heading)


@dataclass(frozen=True)
class Altitude:
    """MSP_ALTITUDE (109): i32 estimated altitude cm, i16 vertical speed cm/s (up +); iNAV
    appends i32 baro altitude cm."""

    COMMAND: ClassVar[int] = Cmd.ALTITUDE
    altitude_cm: int
    vario_cm_s: int
    baro_altitude_cm: int | None = None

    @property
    def altitude_m(self) -> float:
        return self.altitude_cm / 100.0

    @property
    def vario_m_s(self) -> float:
        return self.vario_cm_s / 100.0

    def encode(self) -> bytes:
        out = struct.pack("<ih", self.altitude_cm, self.vario_cm_s)
        if self.baro_altitude_cm is not None:
            out += struct.pack("<i", self.baro_altitude_cm)
        return out

    @classmethod
    def decode(cls, payload: bytes) -> Altitude:
        _need("MSP_ALTITUDE", payload, 6)
        alt, vario = struct.unpack_from("<ih", payload, 0)
        baro = struct.unpack_from("<i", payload, 6)[0] if len(payload) >= 10 else None
        return cls(alt, vario, baro)


@dataclass(frozen=True)
class Analog:
    """MSP_ANALOG (110): u8 battery 0.1 V, u16 mAh drawn, u16 RSSI 0..1023, i16 current
    0.01 A, and on newer Betaflight u16 battery 0.01 V."""

    COMMAND: ClassVar[int] = Cmd.ANALOG
    vbat_decivolt: int
    mah_drawn: int
    rssi: int
    amperage_centiamp: int
    vbat_centivolt: int | None = None

    @property
    def voltage_v(self) -> float:
        if self.vbat_centivolt is not None:
            return self.vbat_centivolt / 100.0
        return self.vbat_decivolt / 10.0

    @property
    def current_a(self) -> float:
        return self.amperage_centiamp / 100.0

    def encode(self) -> bytes:
        out = struct.pack(
            "<BHHh", self.vbat_decivolt, self.mah_drawn, self.rssi, self.amperage_centiamp
        )
        if self.vbat_centivolt is not None:
            out += struct.pack("<H", self.vbat_centivolt)
        return out

    @classmethod
    def decode(cls, payload: bytes) -> Analog:
        _need("MSP_ANALOG", payload, 7)
        v = struct.unpack_from("<BHHh", payload, 0)
        vbat = struct.unpack_from("<H", payload, 7)[0] if len(payload) >= 9 else None
        return cls(v[0], v[1], v[2], v[3], vbat)


# --------------------------------------------------------------------------- RC out

RC_MIN_US = 1000
RC_MAX_US = 2000
MAX_RC_CHANNELS = 18  # Betaflight MAX_SUPPORTED_RC_CHANNEL_COUNT
STICKS = ("roll", "pitch", "yaw", "throttle")  # internal order
_RCMAP_LETTER = {"A": 0, "E": 1, "R": 2, "T": 3}  # Betaflight rcChannelLetters "AERT..."


def parse_rcmap(rcmap: str) -> tuple[int, int, int, int]:
    """Betaflight ``map`` semantics: the string lists which function each of the first four
    channels carries (``TAER`` = channel 1 throttle, 2 roll, 3 pitch, 4 yaw). Returns, for
    roll, pitch, yaw, throttle, the 0-based channel that carries it. A trailing ``1234``
    (Betaflight's 8-letter form) is accepted."""
    s = rcmap.strip().upper() if isinstance(rcmap, str) else ""
    if len(s) == 8 and s.endswith("1234"):
        s = s[:4]
    if len(s) != 4 or sorted(s) != sorted("AETR"):
        raise MspValueError(f"rcmap must be a permutation of AETR (e.g. AETR, TAER), got {rcmap!r}")
    out = [0, 0, 0, 0]
    for channel, letter in enumerate(s):
        out[_RCMAP_LETTER[letter]] = channel
    return (out[0], out[1], out[2], out[3])


@dataclass(frozen=True)
class RcCommand:
    """Sticks and switches to send, µs, in loadcam's internal order (roll, pitch, yaw,
    throttle, aux1, aux2, …). Stick sense (docs/design.md §2): roll high = roll right, pitch high =
    nose down, yaw high = clockwise, throttle high = climb. Values are rounded to whole µs
    and must lie in 1000..2000; at most 18 channels in all."""

    roll: int = 1500
    pitch: int = 1500
    yaw: int = 1500
    throttle: int = 1000
    aux: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in STICKS:
            object.__setattr__(self, name, self._valid(name, getattr(self, name)))
        aux = tuple(self.aux) if isinstance(self.aux, Sequence) else None
        if aux is None:
            raise MspValueError(f"RcCommand.aux must be a sequence of µs values, got {self.aux!r}")
        if len(aux) > MAX_RC_CHANNELS - 4:
            raise MspValueError(
                f"RcCommand carries at most {MAX_RC_CHANNELS} channels ({MAX_RC_CHANNELS - 4} aux), "
                f"got {len(aux)} aux"
            )
        object.__setattr__(
            self, "aux", tuple(self._valid(f"aux{i + 1}", v) for i, v in enumerate(aux))
        )

    @staticmethod
    def _valid(name: str, value: object) -> int:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise MspValueError(f"RcCommand.{name} must be a number of µs, got {value!r}")
        v = round(value)
        if not RC_MIN_US <= v <= RC_MAX_US:
            raise MspValueError(
                f"RcCommand.{name} must be in {RC_MIN_US}..{RC_MAX_US} µs, got {value!r}"
            )
        return v

    @classmethod
    def from_aux(cls, sticks_us: tuple[int, int, int, int], aux_us: Mapping[int, int]) -> RcCommand:
        """Sticks (roll, pitch, yaw, throttle) and AUX channels by RC channel number (1-based,
        >= 5); channels up to the highest given that are not given are 1000 µs."""
        top = max(aux_us) if aux_us else 4
        return cls(*sticks_us, tuple(aux_us.get(ch, RC_MIN_US) for ch in range(5, top + 1)))

    def internal(self) -> tuple[int, ...]:
        """roll, pitch, yaw, throttle, aux… (MSP_RC order)."""
        return (self.roll, self.pitch, self.yaw, self.throttle, *self.aux)

    def to_channels(self, rcmap: str = "AETR") -> list[int]:
        """The channel values in the order the FC reads them from SET_RAW_RC (its rcmap)."""
        where = parse_rcmap(rcmap)
        ch = [0, 0, 0, 0]
        for i, name in enumerate(STICKS):
            ch[where[i]] = getattr(self, name)
        return ch + list(self.aux)

    @classmethod
    def from_channels(cls, channels: Sequence[int], rcmap: str = "AETR") -> RcCommand:
        """The inverse of :meth:`to_channels` (raises if a stick is missing or out of range)."""
        if len(channels) < 4:
            raise MspValueError(
                f"an RC frame needs at least the 4 stick channels, got {len(channels)}"
            )
        where = parse_rcmap(rcmap)
        sticks = [channels[where[i]] for i in range(4)]
        return cls(sticks[0], sticks[1], sticks[2], sticks[3], tuple(channels[4:]))


@dataclass(frozen=True)
class SetRawRc:
    """MSP_SET_RAW_RC (200): u16 µs per channel in the FC's raw channel order (before its
    rcmap), at most 18 channels. Betaflight answers with an empty reply, or ``!`` when more
    than 18 channels are sent."""

    COMMAND: ClassVar[int] = Cmd.SET_RAW_RC
    channels_us: tuple[int, ...]

    @classmethod
    def from_rc(cls, rc: RcCommand, rcmap: str = "AETR") -> SetRawRc:
        return cls(tuple(rc.to_channels(rcmap)))

    def encode(self) -> bytes:
        if len(self.channels_us) > MAX_RC_CHANNELS:
            raise MspValueError(
                f"SET_RAW_RC carries at most {MAX_RC_CHANNELS} channels, got {len(self.channels_us)}"
            )
        for i, v in enumerate(self.channels_us):
            _check_range(f"SET_RAW_RC channel {i + 1}", v, RC_MIN_US, RC_MAX_US)
        return struct.pack(f"<{len(self.channels_us)}H", *self.channels_us)

    @classmethod
    def decode(cls, payload: bytes) -> SetRawRc:
        n = len(payload) // 2
        return cls(struct.unpack_from(f"<{n}H", payload, 0))


def multiple_msp_request(commands: Sequence[int]) -> bytes:
    """MSP_MULTIPLE_MSP (230) request payload: one u8 per read command (v1 numbers only)."""
    if not commands:
        raise MspValueError("MSP_MULTIPLE_MSP needs at least one command")
    for c in commands:
        _check_range("MSP_MULTIPLE_MSP command", c, 1, 254)
    return bytes(commands)


def multiple_msp_replies(commands: Sequence[int], payload: bytes) -> dict[int, bytes]:
    """The replies in an MSP_MULTIPLE_MSP answer: u8 size + payload per command, in request
    order (Betaflight ``msp.c``). The FC stops early when its reply buffer is full, so fewer
    replies than commands is normal; a size running past the end is a decode error."""
    out: dict[int, bytes] = {}
    pos = 0
    for c in commands:
        if pos >= len(payload):
            break
        size = payload[pos]
        if pos + 1 + size > len(payload):
            raise MspDecodeError(
                f"MSP_MULTIPLE_MSP reply for {c} says {size} bytes, only {len(payload) - pos - 1} left"
            )
        out[c] = bytes(payload[pos + 1 : pos + 1 + size])
        pos += 1 + size
    return out
