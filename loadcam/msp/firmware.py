"""What differs between flight-controller firmware releases, keyed by the MSP API version.

Every table here was read from the Betaflight source at the release tag named in the row
(github.com/betaflight/betaflight, files named per table) and the current table was checked
on a Betaflight 2026.12.0-alpha SITL build (MSP API 1.49); docs/fc-setup.md has the
measured facts.

Arming-disable flags (``src/main/fc/runtime_config.h`` ``armingDisableFlags_e``, names from
``src/main/fc/runtime_config.c`` ``armingDisableFlagNames[]``): bit i of the u32 in
MSP_STATUS / MSP_STATUS_EX is flag i. The table grows between releases and flags are
inserted before the last one, which is always the ARM switch ("needs to be the last
element", runtime_config.h); MSP_STATUS sends the flag count just before the flags
(``ARMING_DISABLE_FLAGS_COUNT``). :func:`arming_flag_table` picks the table by API version
and checks it against that count, so a release this module has never seen still names the
ARM switch right and shows the rest as ``BIT<n>`` instead of guessing.

MSP_RAW_IMU units (``src/main/msp/msp.c`` ``case MSP_RAW_IMU``): the gyro is sent as
``gyroRateDps()`` = filtered deg/s divided by the sensor scale (``sensors/gyro_init.c``),
i.e. raw sensor counts, not deg/s despite the name: 2000/32768 deg/s per count for the
±2000 deg/s range every Betaflight gyro driver uses (measured: 163 for 10 deg/s).
The accelerometer is the sensor's raw count (``acc.accADC``) from API 1.46 (4.5) on, so
1 g = the driver's ``acc_1G`` (2048 on the usual ±16 g IMUs, 256 on the SITL's virtual
accelerometer); before 4.5 it was divided down to at most 512 per g (the "multiwii" scale).
MSP does not send ``acc_1G``; :func:`raw_imu_units` says what is known.

iNAV (github.com/iNavFlight/inav, ``src/main/fc/fc_msp.c`` ``case MSP_RAW_IMU``) sends
something else: the accelerometer as ``lrintf(acc.accADCf[i] * 512)`` where ``accADCf``
is in g (``sensors/acceleration.c`` ``accUpdate``: raw counts / ``acc_1G``), so 512 per g
on every sensor; the gyro as ``gyroRateDps(i)`` = ``lrintf(gyro.gyroADCf[axis])``, the
filtered rate already in deg/s (``sensors/gyro.c``: counts × the driver's scale), so whole
deg/s per count. Both in the body frame after sensor and board alignment.
"""

from __future__ import annotations

from dataclasses import dataclass

ApiTuple = tuple[int, int]

_BASE_40 = (
    "NOGYRO",
    "FAILSAFE",
    "RXLOSS",
    "BADRX",
    "BOXFAILSAFE",
    "RUNAWAY",
)
_MID = ("CLI", "CMS", "BST", "MSP", "PARALYZE", "GPS")


def _modern(*tail: str) -> tuple[str, ...]:
    return (
        "NOGYRO",
        "FAILSAFE",
        "RXLOSS",
        "NOT_DISARMED",
        "BOXFAILSAFE",
        "RUNAWAY",
        "CRASH",
        "THROTTLE",
        "ANGLE",
        "BOOTGRACE",
        "NOPREARM",
        "LOAD",
        "CALIB",
        *_MID,
        "RESCUE_SW",
        "DSHOT_TELEM",
        "REBOOT_REQD",
        "DSHOT_BBANG",
        "NO_ACC_CAL",
        "MOTOR_PROTO",
        *tail,
    )


# (first MSP API version, release tag the names were read at, names by bit)
ARMING_FLAG_TABLES: tuple[tuple[ApiTuple, str, tuple[str, ...]], ...] = (
    (
        (1, 41),
        "4.0.0",
        (
            *_BASE_40,
            "THROTTLE",
            "ANGLE",
            "BOOTGRACE",
            "NOPREARM",
            "LOAD",
            "CALIB",
            *_MID,
            "RPMFILTER",
            "ARMSWITCH",
        ),
    ),
    (
        (1, 42),
        "4.1.0",
        (
            *_BASE_40,
            "CRASH",
            "THROTTLE",
            "ANGLE",
            "BOOTGRACE",
            "NOPREARM",
            "LOAD",
            "CALIB",
            *_MID,
            "RESCUE_SW",
            "RPMFILTER",
            "REBOOT_REQD",
            "DSHOT_BBANG",
            "ARMSWITCH",
        ),
    ),
    (
        (1, 43),
        "4.2.0 (same in 4.3.0, 4.4.0)",
        (
            *_BASE_40,
            "CRASH",
            "THROTTLE",
            "ANGLE",
            "BOOTGRACE",
            "NOPREARM",
            "LOAD",
            "CALIB",
            *_MID,
            "RESCUE_SW",
            "RPMFILTER",
            "REBOOT_REQD",
            "DSHOT_BBANG",
            "NO_ACC_CAL",
            "MOTOR_PROTO",
            "ARMSWITCH",
        ),
    ),
    ((1, 46), "4.5.0", _modern("ARMSWITCH")),
    (
        (1, 47),
        "2025.12.1 (and 2026.6.0-rc1)",
        _modern("FLIP_SWITCH", "ALT_HOLD_SW", "POS_HOLD_SW", "ARM_SWITCH"),
    ),
    (
        (1, 48),
        "2026.6.1 (and 2026.12.0-alpha, API 1.49)",
        _modern("FLIP_SWITCH", "ALT_HOLD_SW", "POS_HOLD_SW", "AUTOPILOT_SW", "ARM_SWITCH"),
    ),
)
LATEST_ARMING_FLAGS: tuple[str, ...] = ARMING_FLAG_TABLES[-1][2]

# The names the ARM-switch flag has had (it is always the last bit).
ARM_SWITCH_NAMES = frozenset({"ARMSWITCH", "ARM_SWITCH"})


def _table_for_api(api: ApiTuple) -> tuple[str, ...]:
    chosen = ARMING_FLAG_TABLES[0][2]
    for first, _tag, names in ARMING_FLAG_TABLES:
        if api >= first:
            chosen = names
    return chosen


def arming_flag_table(api: ApiTuple | None = None, count: int | None = None) -> tuple[str, ...]:
    """The flag names by bit for firmware with MSP API ``api`` that reports ``count`` flags.

    With both: the API's table if its length is ``count``; else the newest table of that
    length (a pre-release between two rows); else, for a release newer than every row, the
    API's table with the bits it cannot name as ``BIT<n>`` and the last bit as ARM_SWITCH.
    With only ``count``: the newest table of that length, or the same fallback on the latest
    table. With neither: the latest table."""
    base = _table_for_api(api) if api is not None else LATEST_ARMING_FLAGS
    if count is None or count == len(base) or not 1 <= count <= 32:
        return base
    same_count = [names for _first, _tag, names in ARMING_FLAG_TABLES if len(names) == count]
    if same_count:
        if api is not None:
            # The row whose API version is nearest below, else the newest of that length.
            below = [
                names
                for first, _tag, names in ARMING_FLAG_TABLES
                if len(names) == count and first <= api
            ]
            if below:
                return below[-1]
        return same_count[-1]
    known = base[:-1]
    names = [known[i] if i < len(known) else f"BIT{i}" for i in range(count - 1)]
    return (*names, base[-1] if base[-1] in ARM_SWITCH_NAMES else "ARM_SWITCH")


def arming_flag_names(
    flags: int, api: ApiTuple | None = None, count: int | None = None
) -> list[str]:
    """The names of the set bits of an arming-disable word, lowest first; bits the table
    does not cover as ``BIT<n>``."""
    table = arming_flag_table(api, count)
    return [table[i] if i < len(table) else f"BIT{i}" for i in range(32) if flags >> i & 1]


def arming_flag_bit(name: str, api: ApiTuple | None = None, count: int | None = None) -> int:
    """The mask of flag ``name`` in that firmware's table (any ARM-switch spelling works for
    the last bit). Raises KeyError for a name the table does not have."""
    table = arming_flag_table(api, count)
    if name in ARM_SWITCH_NAMES:
        return 1 << (len(table) - 1)
    return 1 << table.index(name) if name in table else _missing(name)


def _missing(name: str) -> int:
    raise KeyError(f"no arming-disable flag {name!r} in this firmware's table")


# --------------------------------------------------------------------------- RAW_IMU

GYRO_SCALE_2000DPS = 2000.0 / 32768.0  # deg/s per count (Betaflight drivers/accgyro)


@dataclass(frozen=True)
class RawImuUnits:
    """How to read MSP_RAW_IMU from one firmware: deg/s per gyro count, counts per g of the
    accelerometer (None when the firmware sends the sensor's own scale, which MSP does not
    report: calibrate from the magnitude at rest), and a one-line description."""

    gyro_deg_s_per_count: float
    acc_counts_per_g: float | None
    text: str


def raw_imu_units(variant: str | None, api: ApiTuple | None) -> RawImuUnits:
    """MSP_RAW_IMU units for a firmware variant (``BTFL``, ``INAV``) and API version."""
    if variant == "BTFL" and api is not None and api >= (1, 46):
        return RawImuUnits(
            GYRO_SCALE_2000DPS,
            None,
            "gyro in raw counts (2000/32768 deg/s each); accelerometer in the sensor's "
            "counts (1 g = acc_1G: 2048 on ±16 g IMUs, 256 in SITL)",
        )
    if variant == "BTFL":
        return RawImuUnits(
            GYRO_SCALE_2000DPS,
            512.0,
            "gyro in raw counts (2000/32768 deg/s each); accelerometer 512 per g",
        )
    if variant == "INAV":
        return RawImuUnits(
            1.0, 512.0, "gyro in whole deg/s; accelerometer 512 per g (iNAV fc_msp.c)"
        )
    return RawImuUnits(
        1.0, 512.0, f"assumed deg/s and 512 per g (not checked against {variant or 'this FC'})"
    )
