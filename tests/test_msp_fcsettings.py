"""The FC settings doctor reads (loadcam/msp/fcsettings.py): payloads as a Betaflight
2026.12.0-alpha SITL sent them, and the verdicts against the config."""

from __future__ import annotations

import dataclasses

import pytest

from loadcam.config import load_config
from loadcam.msp import fcsettings as fs

# Read from the SITL after `feature -RX_UDP; feature RX_MSP; aux 0 0 0 1700 2100 0 0;
# aux 1 1 1 1700 2100 0 0; set serial_update_rate_hz = 1000` (Betaflight's default rates).
FEATURES = b"\x80@@\x10"  # 0x10404080: GPS, RX_MSP, AIRMODE, ANTI_GRAVITY
MODE_RANGES = b"\x00\x00\x20\x30\x01\x01\x20\x30" + bytes(72)
RC_TUNING = bytes.fromhex("070043434300320000000007070000" + "64ce07ce07ce070332")
PID_ADVANCED = bytes(17) + b"\x3c" + bytes(43)  # angle_limit 60 at byte 17


def cfg(**control: object):
    c = load_config(None)
    return dataclasses.replace(c, control=dataclasses.replace(c.control, **control))


def verdicts(settings: dict, config=None) -> dict[str, str]:
    return {name: level for name, level, _m, _f in fs.problems(settings, config or cfg())}


def test_decode_the_sitl_answers() -> None:
    assert fs.receiver_of(fs.decode_features(FEATURES)) == "RX_MSP"
    ranges = fs.decode_mode_ranges(MODE_RANGES)
    assert ranges == [fs.ModeRange(0, 0, 1700, 2100), fs.ModeRange(1, 1, 1700, 2100)]
    assert fs.decode_angle_limit(PID_ADVANCED) == 60
    rates = fs.decode_rc_tuning(RC_TUNING)
    # Betaflight's defaults: ACTUAL, centre 70 deg/s, max 670 deg/s, no expo: not linear.
    assert (
        rates.rates_type == "ACTUAL" and rates.rc_rate == (7, 7, 7) and rates.rate == (67, 67, 67)
    )
    assert rates.full_stick_deg_s(2) == 670.0 and rates.linear(0) is False
    with pytest.raises(ValueError, match="needs 18 bytes"):
        fs.decode_angle_limit(bytes(5))


def test_betaflight_defaults_fail_with_fixes() -> None:
    found = {
        "features": fs.decode_features(FEATURES),
        "mode_ranges": fs.decode_mode_ranges(MODE_RANGES),
        "angle_limit_deg": 60,
        "rates": fs.decode_rc_tuning(RC_TUNING),
        "serial_update_rate_hz": 100,
    }
    out = {n: (lvl, fix) for n, lvl, _m, fix in fs.problems(found, cfg())}
    assert out["receiver mode"][0] == "OK"
    assert out["angle mode"] == ("FAIL", out["angle mode"][1])  # ANGLE on AUX2: not driven
    assert "aux 1 1 0 900 2100 0 0" in out["angle mode"][1]
    assert out["angle_limit"][0] == "FAIL" and "set angle_limit = 30" in out["angle_limit"][1]
    assert (
        out["rates"][0] == "FAIL" and "set yaw_rc_rate = 18; set yaw_srate = 18" in out["rates"][1]
    )
    assert out["msp rate"][0] == "FAIL" and "serial_update_rate_hz = 1000" in out["msp rate"][1]
    assert "arm switch" not in out  # ARM 1700..2100 on AUX1 holds arm_us 1800, not 1000
    no_arm = dict(found, mode_ranges=[fs.ModeRange(1, 0, 900, 2100)])
    assert verdicts(no_arm)["arm switch"] == "FAIL"
    # The generated SITL configuration passes every check.
    good = dict(
        found,
        mode_ranges=[fs.ModeRange(0, 0, 1700, 2100), fs.ModeRange(1, 0, 900, 2100)],
        angle_limit_deg=30,
        rates=fs.Rates("ACTUAL", (20, 20, 18), (0, 0, 0), (20, 20, 18)),
        serial_update_rate_hz=1000,
    )
    assert set(verdicts(good).values()) == {"OK"}


def test_not_readable_fails_but_a_setting_the_firmware_lacks_warns() -> None:
    # A reply loadcam cannot read leaves the check unproven: FAIL, with the reason.
    missing: dict[str, object] = {
        k: None
        for k in ("features", "mode_ranges", "angle_limit_deg", "rates", "serial_update_rate_hz")
    }
    missing.update({f"{k}_error": f"{k} was odd" for k in list(missing)})
    assert set(verdicts(missing).values()) == {"FAIL"}
    assert "not read: rates was odd" in [r[2] for r in fs.problems(missing, cfg())]
    # MSP2_CLI_SETTING came with API 1.48: refused by an older firmware is a WARN.
    old = dict(missing, api=(1, 46), serial_update_rate_hz_refused=True)
    assert verdicts(old)["msp rate"] == "WARN"
    new = dict(old, api=(1, 49))
    assert verdicts(new)["msp rate"] == "FAIL"


def test_cli_setting_request_and_answer() -> None:
    req = fs.cli_setting_request("serial_update_rate_hz")
    assert req.startswith(b"serial_update_rate_hz\0") and len(req) >= len(
        "serial_update_rate_hz = 1000"
    )
    assert fs.parse_cli_setting("serial_update_rate_hz", b"serial_update_rate_hz = 1000") == "1000"
    with pytest.raises(ValueError, match="unexpected"):
        fs.parse_cli_setting("serial_update_rate_hz", b"angle_limit = 60")
