"""MSP codec and messages: golden bytes laid out by hand from the protocol, round trips,
and hypothesis fuzzing of the streaming parser.

Where the golden figures come from:
* payloads: field by field from the layouts in Betaflight ``msp.c`` (little-endian), each
  annotated below;
* v1 checksum: XOR of size, command and every payload byte (``msp_serial.c``), the XOR
  chain written next to short frames;
* v2 CRC: CRC-8/DVB-S2 (poly 0xD5, init 0) over flags, command (2), size (2), payload,
  computed bit by bit outside the module; the register after each byte is listed for
  the short frames. (The same routine gives 0x8F for ``$X< 00 6400 0000``.)
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from loadcam.msp import (
    ARMING_DISABLE_FLAG_NAMES,
    Altitude,
    Analog,
    ApiVersion,
    Direction,
    FcVariant,
    FcVersion,
    Motor,
    MspAttitude,
    MspDecodeError,
    MspFrame,
    MspParser,
    MspValueError,
    RawGps,
    RawImu,
    Rc,
    RcCommand,
    SetRawRc,
    Status,
    attitude_from_msp,
    crc8_dvb_s2,
    encode_frame,
    msp_from_attitude,
    parse_rcmap,
)
from loadcam.msp.codec import request_bytes
from loadcam.types import Attitude

H = bytes.fromhex

# --------------------------------------------------------------------------- goldens

# (message, command, payload, v1 XOR checksum, v2 CRC8)
GOLDEN = [
    # protocol 0, API 1.46 (0x2e). XOR 03^01^00^01^2e = 2d. CRC regs 00 d5 0b 29 58 e6 82 9c.
    (ApiVersion(0, 1, 46), 1, H("00012e"), 0x2D, 0x9C),
    # "BTFL". XOR 04^02^42^54^46^4c = 1a. CRC regs 00 7f 16 2d a6 28 bc d2 15.
    (FcVariant("BTFL"), 2, H("4254464c"), 0x1A, 0x15),
    # 4.5.1. XOR 03^03^04^05^01 = 00. CRC regs 00 aa 1d fa d2 a1 b5 e7.
    (FcVersion(4, 5, 1), 3, H("040501"), 0x00, 0xE7),
    # cycle 125 µs | i2c 0 | sensors 0x2b (acc, baro, gps, gyro) | modes 1 (ARM) | profile 0 |
    # load 12 % | gyro cycle 0 | 0 extra mode bytes | 29 flag names | flags 0x10000084 =
    # RXLOSS (bit 2), THROTTLE (7), bit 28 = ARM_SWITCH in the 29-flag table (Betaflight
    # 2025.12, API 1.47) | config state 0 | CPU 40 °C.
    (
        Status(125, 0, 0x2B, 1, 0, 12, 29, 0x10000084, False, 40),
        101,
        H("7d0000002b0001000000000c000000001d84000010002800"),
        0x87,
        0x59,
    ),
    # acc (0, 0, 512 = 1 g before 4.5) | gyro (1, -1, 0) counts | mag 0.
    (
        RawImu((0, 0, 512), (1, -1, 0), (0, 0, 0)),
        102,
        H("0000000000020100ffff0000000000000000"),
        0x77,
        0x11,
    ),
    # four motors at 1200 (0x04b0), four unused 0.
    (Motor((1200, 1200, 1200, 1200, 0, 0, 0, 0)), 104, H("b004" * 4 + "0000" * 4), 0x78, 0x21),
    # internal order: roll, pitch, yaw 1500 (0x05dc), throttle 1000 (0x03e8), aux1 1800 (0x0708).
    (Rc((1500, 1500, 1500, 1000, 1800)), 105, H("dc05dc05dc05e8030807"), 0x5E, 0x34),
    # fix 1 | 12 sats | lat 558721000 (0x214d67e8) | lon -42892000 (0xfd718520) | 40 m |
    # 150 cm/s | course 1800 (180.0°) | hdop 90.
    (
        RawGps(1, 12, 558721000, -42892000, 40, 150, 1800, 90),
        106,
        H("010ce8674d21208571fd2800960008075a00"),
        0x54,
        0xA4,
    ),
    # roll +15 (1.5°) | pitch -20 (0xffec: 2.0° nose UP) | heading 270.
    # XOR 06^6c^0f^00^ec^ff^0e^01 = 79. CRC regs 00 ee 7e 42 e2 d4 de 89 ea 28 58.
    (MspAttitude(15, -20, 270), 108, H("0f00ecff0e01"), 0x79, 0x58),
    # 1000 cm | vario -50 cm/s (0xffce). CRC regs ... ce 00 f9.
    (Altitude(1000, -50), 109, H("e8030000ceff"), 0xB1, 0xF9),
    # 16.4 V (164) | 1000 mAh | RSSI 1023 | 5.00 A (500) | 16.40 V (1640 = 0x0668).
    (Analog(164, 1000, 1023, 500, 1640), 110, H("a4e803ff03f4016806"), 0x4F, 0x6D),
    # TAER order: throttle 1000, roll 1500, pitch 1500, yaw 1500, aux1 1800.
    (
        SetRawRc.from_rc(RcCommand(1500, 1500, 1500, 1000, (1800,)), "TAER"),
        200,
        H("e803dc05dc05dc050807"),
        0xFF,
        0x05,
    ),
]


def _v1(direction: bytes, command: int, payload: bytes, checksum: int) -> bytes:
    return b"$M" + direction + bytes((len(payload), command)) + payload + bytes((checksum,))


def _v2(direction: bytes, command: int, payload: bytes, crc: int) -> bytes:
    n = len(payload)
    return (
        b"$X"
        + direction
        + bytes((0, command & 0xFF, command >> 8, n & 0xFF, n >> 8))
        + payload
        + bytes((crc,))
    )


@pytest.mark.parametrize(
    "msg,command,payload,xor,crc", GOLDEN, ids=[type(g[0]).__name__ for g in GOLDEN]
)
def test_golden_messages_v1_and_v2(
    msg: object, command: int, payload: bytes, xor: int, crc: int
) -> None:
    assert command == msg.COMMAND  # type: ignore[attr-defined]
    assert msg.encode() == payload  # type: ignore[attr-defined]
    assert type(msg).decode(payload) == msg  # type: ignore[attr-defined]
    v1 = encode_frame(MspFrame(1, Direction.REPLY, command, payload))
    v2 = encode_frame(MspFrame(2, Direction.REPLY, command, payload))
    assert v1 == _v1(b">", command, payload, xor)
    assert v2 == _v2(b">", command, payload, crc)
    parser = MspParser()
    frames = parser.feed(v1 + v2)
    assert [(f.version, f.command, f.payload) for f in frames] == [
        (1, command, payload),
        (2, command, payload),
    ]


def test_golden_requests() -> None:
    # ATTITUDE request: v1 XOR 00^6c = 6c; v2 CRC regs 00 ee 7e c3 d8.
    assert request_bytes(108) == H("244d3c006c6c")
    assert request_bytes(108, version=2) == H("24583c006c000000d8")
    # API_VERSION request: XOR 00^01 = 01; v2 CRC regs 00 d5 0b 83 45.
    assert request_bytes(1) == H("244d3c000101")
    assert request_bytes(1, version=2) == H("24583c000100000045")
    assert crc8_dvb_s2(H("0064000000")) == 0x8F


def test_golden_error_reply_v1() -> None:
    # '$M!' size 0, command 200: XOR 00^c8 = c8.
    frame = MspParser().feed(H("244d2100c8c8"))
    assert frame == [MspFrame(1, Direction.ERROR, 200, b"")]


def test_golden_jumbo_v1() -> None:
    # 300-byte payload of zeros, command 0x20: size byte 255, then 300 = 0x012c LE.
    # XOR ff^20^2c^01 (^ 300 zeros) = f2.
    payload = bytes(300)
    wire = H("244d3eff202c01") + payload + H("f2")
    assert encode_frame(MspFrame(1, Direction.REPLY, 0x20, payload)) == wire
    assert MspParser().feed(wire) == [MspFrame(1, Direction.REPLY, 0x20, payload)]


def test_golden_v2_over_v1() -> None:
    # ATTITUDE request as v2 tunnelled in v1: outer '$M<' size 6, command 255; inner
    # flags 00, cmd 6c 00, size 00 00, CRC d8 (as above). Outer XOR 06^ff^00^6c^00^00^00^d8 = 4d.
    wire = H("244d3c06ff006c000000d84d")
    frame = MspFrame(2, Direction.REQUEST, 108, b"", 0, tunnelled=True)
    assert encode_frame(frame) == wire
    assert MspParser().feed(wire) == [frame]


def test_status_names_and_short_layouts() -> None:
    status = GOLDEN[3][0]
    assert isinstance(status, Status)
    assert status.arming_disable_names == ["RXLOSS", "THROTTLE", "ARM_SWITCH"]
    assert status.armed
    assert len(ARMING_DISABLE_FLAG_NAMES) == 30  # the newest table (API 1.48+)
    # iNAV / MultiWii send only the first 11 bytes: no arming flags, not an error.
    legacy = Status.decode(H("7d0000002b000000000000"))
    assert legacy.arming_disable_flags is None and legacy.arming_disable_names is None
    # A newer firmware appending fields still decodes.
    longer = Status.decode(GOLDEN[3][2] + H("0307"))
    assert longer.arming_disable_flags == 0x10000084


@pytest.mark.parametrize(
    "cls,payload",
    [
        (MspAttitude, H("0f00ecff0e")),
        (Altitude, H("e8030000ce")),
        (ApiVersion, b""),
        (RawGps, bytes(15)),
        (Analog, bytes(6)),
        (Status, bytes(10)),
        (RawImu, bytes(17)),
    ],
)
def test_short_payloads_are_refused_with_a_reason(cls: type, payload: bytes) -> None:
    with pytest.raises(MspDecodeError, match="needs at least"):
        cls.decode(payload)  # type: ignore[attr-defined]


def test_altitude_is_signed_32_bit_cm() -> None:
    # The thesis' library read ALTITUDE wrongly; -1.5 m and 12.34 m, vario +0.2 m/s.
    neg = Altitude.decode(H("6affffff1400"))  # 0xffffff6a = -150
    assert neg.altitude_m == pytest.approx(-1.5) and neg.vario_m_s == pytest.approx(0.2)
    assert Altitude.decode(H("d20400000000")).altitude_m == pytest.approx(12.34)
    # iNAV appends the baro altitude.
    assert Altitude.decode(H("d2040000000064000000")).baro_altitude_cm == 100


def test_attitude_sign_edge() -> None:
    att = attitude_from_msp(MspAttitude(15, -20, 270))
    assert att.roll == pytest.approx(math.radians(1.5))
    assert att.pitch == pytest.approx(math.radians(2.0))  # MSP pitch -2.0 = nose UP 2.0
    assert att.yaw == pytest.approx(math.radians(-90.0))
    assert msp_from_attitude(att) == MspAttitude(15, -20, 270)
    assert attitude_from_msp(MspAttitude(0, 100, 0)).pitch < 0  # MSP nose down -> loadcam negative


@given(
    st.floats(-math.pi + 0.01, math.pi - 0.01),
    st.floats(-1.5, 1.5),
    st.floats(-math.pi, math.pi - 0.01),
)
def test_attitude_round_trip_within_firmware_resolution(
    roll: float, pitch: float, yaw: float
) -> None:
    back = attitude_from_msp(msp_from_attitude(Attitude(roll, pitch, yaw)))
    assert abs(back.roll - roll) <= math.radians(0.05) + 1e-9
    assert abs(back.pitch - pitch) <= math.radians(0.05) + 1e-9
    dyaw = (back.yaw - yaw + math.pi) % (2 * math.pi) - math.pi
    assert abs(dyaw) <= math.radians(0.5) + 1e-9


# --------------------------------------------------------------------------- RC


@pytest.mark.parametrize(
    "rcmap,expected",
    [
        ("AETR", [1100, 1200, 1400, 1300, 1800]),
        ("TAER", [1400, 1100, 1200, 1300, 1800]),
        ("taer1234", [1400, 1100, 1200, 1300, 1800]),
        ("RETA", [1300, 1200, 1400, 1100, 1800]),
    ],
)
def test_rcmap_orders_channels_like_betaflight(rcmap: str, expected: list[int]) -> None:
    rc = RcCommand(roll=1100, pitch=1200, yaw=1300, throttle=1400, aux=(1800,))
    assert rc.to_channels(rcmap) == expected
    assert RcCommand.from_channels(expected, rcmap) == rc


@pytest.mark.parametrize("rcmap", ["", "AETT", "AETRX", "ABCD", "AETR5678"])
def test_bad_rcmap_is_refused(rcmap: str) -> None:
    with pytest.raises(MspValueError, match="permutation of AETR"):
        parse_rcmap(rcmap)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"throttle": 999}, "throttle must be in 1000..2000"),
        ({"roll": 2001}, "roll must be in 1000..2000"),
        ({"aux": (1500, 2500)}, "aux2 must be in 1000..2000"),
        ({"aux": (1500,) * 15}, "at most 18 channels"),
        ({"yaw": float("nan")}, "yaw must be a number"),
        ({"pitch": True}, "pitch must be a number"),
    ],
)
def test_rc_out_of_range_is_refused_with_a_clear_error(
    kwargs: dict[str, object], match: str
) -> None:
    with pytest.raises(MspValueError, match=match):
        RcCommand(**kwargs)  # type: ignore[arg-type]


def test_rc_values_are_rounded_to_whole_us() -> None:
    rc = RcCommand(roll=1500.4, pitch=1499.6, aux=(1700.2,))  # type: ignore[arg-type]
    assert rc.internal() == (1500, 1500, 1500, 1000, 1700)
    with pytest.raises(MspValueError, match="at most 18 channels"):
        SetRawRc(tuple([1500] * 19)).encode()


# --------------------------------------------------------------------------- parser fuzzing

frames_st = st.builds(
    MspFrame,
    version=st.sampled_from([1, 2]),
    direction=st.sampled_from(list(Direction)),
    command=st.integers(0, 254),
    payload=st.binary(max_size=300),
).flatmap(
    lambda f: st.sampled_from(
        [f]
        if f.version == 1
        else [f, MspFrame(2, f.direction, f.command, f.payload, 0, tunnelled=True)]
    )
)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=2000), st.integers(1, 64))
def test_random_bytes_never_raise(data: bytes, chunk: int) -> None:
    parser = MspParser(max_payload=512)
    for i in range(0, len(data), chunk):
        for f in parser.feed(data[i : i + chunk]):
            assert isinstance(f, MspFrame)
    parser.resync()
    assert parser.pending <= len(data)


@settings(max_examples=300)
@given(frames_st, st.data())
def test_a_mutated_byte_is_never_accepted_as_the_frame(
    frame: MspFrame, data: st.DataObject
) -> None:
    wire = bytearray(encode_frame(frame))
    i = data.draw(st.integers(3, len(wire) - 1), label="index")  # header magic kept
    wire[i] ^= data.draw(st.integers(1, 255), label="xor")
    parser = MspParser()
    got = parser.feed(bytes(wire)) + parser.resync()
    while parser.pending:
        got += parser.resync()
    # The corrupted frame is rejected; anything the parser found inside it must verify
    # on its own (it re-encodes to bytes that occur in the stream), never the original.
    assert frame not in got
    for f in got:
        assert encode_frame(f) in bytes(wire)
    rejected = sum(
        parser.counters[r]
        for r in ("bad_checksum", "bad_crc", "oversize", "bad_tunnel", "bad_header")
    )
    if rejected == 0:
        # Only possible when the mutation hit the size byte and a shorter span happens to
        # carry a matching XOR (1 in 256 for v1): a different, self-consistent frame.
        assert got and all(len(encode_frame(f)) < len(wire) for f in got)


def _no_header(b: bytes) -> bool:
    return b"$M" not in b and b"$X" not in b


@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.binary(max_size=40).filter(_no_header), frames_st), max_size=8),
    st.binary(max_size=40).filter(_no_header),
    st.integers(1, 50),
)
def test_valid_frames_buried_in_garbage_are_all_recovered(
    parts: list[tuple[bytes, MspFrame]], tail: bytes, chunk: int
) -> None:
    stream = b"".join(g + encode_frame(f) for g, f in parts) + tail
    parser = MspParser()
    got: list[MspFrame] = []
    for i in range(0, len(stream), chunk):
        got += parser.feed(stream[i : i + chunk])
    assert got == [f for _, f in parts]


def test_oversize_and_bad_checksum_are_counted_and_skipped() -> None:
    good = encode_frame(MspFrame(1, Direction.REPLY, 108, H("0f00ecff0e01")))
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    big = encode_frame(MspFrame(2, Direction.REPLY, 7, bytes(100)))
    parser = MspParser(max_payload=64)
    got = parser.feed(b"noise" + bytes(bad) + big + good)
    assert got == [MspFrame(1, Direction.REPLY, 108, H("0f00ecff0e01"))]
    assert parser.counters["bad_checksum"] == 1
    assert parser.counters["oversize"] == 1
    assert parser.counters["garbage_bytes"] >= 5


def test_resync_frees_frames_held_behind_a_stray_header() -> None:
    # A stray "$M>" with size 200 would make the parser wait for 200 bytes that never come.
    good = encode_frame(MspFrame(1, Direction.REPLY, 108, H("0f00ecff0e01")))
    parser = MspParser()
    assert parser.feed(H("244d3ec86c") + good) == []
    assert parser.resync() == [MspFrame(1, Direction.REPLY, 108, H("0f00ecff0e01"))]


def test_length_byte_is_unsigned() -> None:
    # The thesis' library read the size as a signed byte: 200 (0xc8) became -56.
    payload = bytes(range(200))
    wire = encode_frame(MspFrame(1, Direction.REPLY, 105, payload))
    assert wire[3] == 0xC8
    assert MspParser().feed(wire) == [MspFrame(1, Direction.REPLY, 105, payload)]
    assert len(Rc.decode(payload).channels_us) == 100


# Fixed layouts (not the variable-length channel lists, where extra bytes are more channels).
FIXED = [g for g in GOLDEN if not isinstance(g[0], Rc | Motor | SetRawRc)]


@pytest.mark.parametrize(
    "msg,payload", [(g[0], g[2]) for g in FIXED], ids=[type(g[0]).__name__ for g in FIXED]
)
def test_newer_firmware_appending_fields_still_decodes(msg: object, payload: bytes) -> None:
    extended = type(msg).decode(payload + H("0102030405060708"))  # type: ignore[attr-defined]
    fields = {k: v for k, v in vars(msg).items() if v is not None}
    # Every field the known layout carries decodes as before (Status and RawGps/Analog/
    # Altitude may read some of the appended bytes as their optional tail fields).
    optional = {"cpu_temp_c", "hdop_centi", "vbat_centivolt", "baro_altitude_cm", "reboot_required"}
    for name, value in fields.items():
        if name not in optional:
            assert getattr(extended, name) == value, name


def test_xor_weakness_a_shorter_frame_can_verify() -> None:
    # '$M>' 02 01 07 07 cs: mutate size 02 -> 01 and the parser sees '$M>' 01 01 07 + cs 07,
    # whose XOR (01^01^07 = 07) matches: a different, self-consistent frame, never the
    # original. (MSP v2's CRC8 is the cure; the property test allows for this case.)
    wire = bytearray(encode_frame(MspFrame(1, Direction.REPLY, 1, b"\x07\x07")))
    wire[3] = 0x01
    got = MspParser().feed(bytes(wire))
    assert got == [MspFrame(1, Direction.REPLY, 1, b"\x07")]
