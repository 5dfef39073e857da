"""Firmware facts keyed by release: arming-disable flag tables and MSP_RAW_IMU units.

The expected names are Betaflight's ``armingDisableFlagNames[]`` at each release tag
(``src/main/fc/runtime_config.c``); the MSP_STATUS bytes and RAW_IMU values in the last
tests were read from a Betaflight 2026.12.0-alpha SITL (MSP API 1.49)."""

from __future__ import annotations

import pytest

from loadcam.msp import RawImu, Status
from loadcam.msp.firmware import (
    ARMING_FLAG_TABLES,
    arming_flag_bit,
    arming_flag_names,
    arming_flag_table,
    raw_imu_units,
)
from loadcam.msp.messages import FcVersion


def test_the_arm_switch_is_the_last_bit_of_every_table() -> None:
    for _api, tag, names in ARMING_FLAG_TABLES:
        assert names[-1] in ("ARMSWITCH", "ARM_SWITCH"), tag
        assert len(set(names)) == len(names), tag
    sizes = [len(n) for _a, _t, n in ARMING_FLAG_TABLES]
    assert sizes == [20, 24, 26, 26, 29, 30]


@pytest.mark.parametrize(
    "api,count,bit,name",
    [
        ((1, 41), 20, 19, "ARMSWITCH"),  # 4.0
        ((1, 41), 20, 3, "BADRX"),
        ((1, 42), 24, 23, "ARMSWITCH"),  # 4.1
        ((1, 45), 26, 25, "ARMSWITCH"),  # 4.4: still BADRX and RPMFILTER
        ((1, 45), 26, 20, "RPMFILTER"),
        ((1, 46), 26, 3, "NOT_DISARMED"),  # 4.5 renamed bit 3 and bit 20
        ((1, 46), 26, 20, "DSHOT_TELEM"),
        ((1, 47), 29, 28, "ARM_SWITCH"),  # 2025.12
        ((1, 48), 29, 28, "ARM_SWITCH"),  # 2026.6.0-rc1 (no AUTOPILOT_SW yet)
        ((1, 48), 30, 28, "AUTOPILOT_SW"),  # 2026.6.1
        ((1, 49), 30, 29, "ARM_SWITCH"),  # 2026.12.0-alpha (the SITL measured)
        ((1, 49), 30, 28, "AUTOPILOT_SW"),
    ],
)
def test_names_follow_the_release(api: tuple[int, int], count: int, bit: int, name: str) -> None:
    assert arming_flag_names(1 << bit, api, count) == [name]


def test_a_release_newer_than_every_table_still_names_the_arm_switch() -> None:
    table = arming_flag_table((1, 52), 32)
    assert len(table) == 32 and table[31] == "ARM_SWITCH"
    assert table[29:31] == ("BIT29", "BIT30")  # not guessed
    assert table[:29] == arming_flag_table((1, 49))[:29]
    # Bits beyond the reported count are never named.
    assert arming_flag_names(1 << 31, (1, 46), 26) == ["BIT31"]


def test_count_alone_picks_the_newest_table_of_that_size() -> None:
    assert arming_flag_table(None, 26)[3] == "NOT_DISARMED"
    assert arming_flag_table(None, 20)[-1] == "ARMSWITCH"
    assert arming_flag_table(None, None)[-1] == "ARM_SWITCH"


def test_bits_by_name() -> None:
    assert arming_flag_bit("ARM_SWITCH", (1, 46)) == 1 << 25
    assert arming_flag_bit("ARMSWITCH", (1, 49)) == 1 << 29
    assert arming_flag_bit("ANGLE", (1, 41)) == 1 << 7
    with pytest.raises(KeyError, match="NOT_DISARMED"):
        arming_flag_bit("NOT_DISARMED", (1, 45))


def test_status_from_the_sitl() -> None:
    # MSP_STATUS (27 bytes) as the SITL sent it 2 s after boot, before FDM and RC: count 30,
    # flags 0x304; then the same with bit 29 set (what loadcam once printed as BIT29).
    wire = bytes.fromhex("fe030000270000000000000000000000" + "1e04030000" + "000000040300")
    st = Status.decode(wire)
    assert len(wire) == 27 and st.arming_disable_count == 30
    assert st.arming_disable_names == ["RXLOSS", "ANGLE", "BOOTGRACE"]
    armsw = Status.decode(wire[:17] + (0x304 | 1 << 29).to_bytes(4, "little") + wire[21:])
    assert armsw.arming_disable_names == ["RXLOSS", "ANGLE", "BOOTGRACE", "ARM_SWITCH"]


def test_raw_imu_units_per_release() -> None:
    new = raw_imu_units("BTFL", (1, 49))
    old = raw_imu_units("BTFL", (1, 45))
    # SITL: yawing 10 deg/s read 163 counts; level accelerometer 256 counts (acc_1G = 256).
    imu = RawImu((0, 0, 256), (0, 0, 163), (0, 0, 0))
    assert imu.gyro_deg_s(new)[2] == pytest.approx(9.95, abs=0.01)
    assert imu.acc_g(new) == pytest.approx((0.0, 0.0, 1.0))  # scale unknown: normalised
    assert new.acc_counts_per_g is None and old.acc_counts_per_g == 512
    assert RawImu((0, 0, 512), (0, 0, 0), (0, 0, 0)).acc_g(old)[2] == 1.0


def test_inav_raw_imu_is_deg_s_and_512_per_g() -> None:
    # iNAV fc_msp.c: acc = accADCf (g) * 512, gyro = lrintf(gyroADCf) (deg/s).
    units = raw_imu_units("INAV", (2, 5))
    imu = RawImu((0, 0, 512), (10, -3, 0), (0, 0, 0))
    assert imu.gyro_deg_s(units) == (10.0, -3.0, 0.0)
    assert imu.acc_g(units) == (0.0, 0.0, 1.0)
    assert "not checked" not in units.text
    assert "not checked" in raw_imu_units("EMUF", (1, 40)).text


@pytest.mark.parametrize(
    "wire,shown",
    [
        # Betaflight 2026.12.0-alpha SITL, MSP API 1.49: recorded from the firmware.
        ("1a0c000f323032362e31322e302d616c706861", "2026.12.0-alpha"),
        # The 3-byte shape Betaflight keeps for HD VTX ports (msp.c): year since 2000.
        ("1a0c00", "2026.12.0"),
        # Betaflight 4.5.5 and iNAV (major, minor, patch; 3 bytes).
        ("040505", "4.5.5"),
        ("080001", "8.0.1"),
        # A string that runs past the payload or is not printable: the numbers.
        ("1a0c000f3230", "2026.12.0"),
        ("1a0c0002ff01", "2026.12.0"),
    ],
)
def test_fc_version_shows_the_release_name(wire: str, shown: str) -> None:
    version = FcVersion.decode(bytes.fromhex(wire))
    assert str(version) == shown
    if len(wire) > 6 and version.text is not None:
        assert version.encode() == bytes.fromhex(wire)
