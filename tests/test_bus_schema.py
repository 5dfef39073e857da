"""The typed schema keeps the wire as it was (schema 1): golden bytes per topic."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

from loadcam import schema
from loadcam.bus import topics

GOLDEN = Path(__file__).parent / "golden" / "wire.jsonl"

# One message per JSON topic as loadcam's producers write it; the golden bytes were written
# by the dict encoder this schema replaced, so equality proves the wire is unchanged.
WIRE_CASES = [
    ("load", {"seq": 7, "t_capture_ns": 123000000, "valid": True, "pixel": [331.7, 383.95],
              "area_px": 2388.0, "load_ned_m": [0.225177, 0.127717, 0.965911],
              "swing_rad": [0.131461, 0.229033], "latency_ms": 5.0, "reason": "ok",
              "attitude_stale": False, "roi": True, "gimbal_rad": [0.0, 0.0]}),
    ("load", {"seq": 8, "t_capture_ns": 156333333, "valid": False, "pixel": None, "area_px": 0.0,
              "load_ned_m": None, "swing_rad": None, "latency_ms": 4.25, "reason": "bad_shape",
              "attitude_stale": True, "roi": False, "gimbal_rad": [0.18, -0.1]}),
    ("status", {"process": "track", "state": "running", "fps": 29.7, "detection_rate": 0.98,
                "latency_ms": {"p50": 11.0, "p99": 31.5}, "processing_ms": {"p50": 3.0, "p99": 6.5},
                "drops": {"bus_bad_json": 1}, "source": {"name": "sim", "state": "ok", "counters": {}},
                "peers": 1, "attitude": {"received": 10, "age_ms": 4.0, "stale_frames": 0},
                "counters": {"frames": 40, "bus": {"sent": 3}}, "last_error": ""}),
    ("status", {"process": "control", "state": "running", "fps": 100.0,
                "counters": {"loops": 5, "overruns": 0}, "last_error": "", "overruns": 0,
                "link_state": "up", "mode": "position_hold", "armed": True, "fc_armed": True,
                "fc_arming_disabled": [], "last_event": "mode manual -> position_hold (bus)"}),
    ("vehicle/attitude", {"roll_rad": 0.1, "pitch_rad": -0.2, "yaw_rad": 3.0}),
    ("vehicle/pose", {"pos_ned_m": [1.0, 2.0, -1.5], "vel_ned_m_s": [0.1, 0.0, 0.0], "yaw_rad": 0.5,
                      "source": "sim"}),
    ("vehicle/pose", {"pos_ned_m": [1.0, 2.0, -1.5], "yaw_rad": 0.0}),
    ("sim/truth", {"t_sim_s": 1.5, "vehicle_pos_ned_m": [0.0, 0.0, -1.8],
                   "vehicle_vel_ned_m_s": [0.0, 0.0, 0.0], "load_ned_m": [0.0, 0.1, 0.99],
                   "load_pos_ned_m": [0.0, 0.1, -0.81], "swing_rad": [0.1, 0.0], "swing_deg": 5.7,
                   "attitude_rad": [0.0, 0.0, 0.0], "thrust_n": 8.2, "tension_n": 1.0,
                   "slack": False, "rc_us": [1500, 1500, 1500, 1360], "armed": True,
                   "failsafe": False, "held": False, "phase": "hold", "camera_on": True,
                   "ref_ned_m": [0.0, 0.0, -1.8]}),
    ("control/state", {"mode": "swing_free_loiter", "armed": True, "setpoint_ned_m": [0.0, 0.0, -1.8],
                       "rc_us": {"roll": 1500, "pitch": 1480, "yaw": 1500, "throttle": 1360,
                                 "aux": {"5": 1800}},
                       "flags": [], "swing": {"angle_rad": [0.01, 0.02], "rate_rad_s": [0.0, 0.1],
                                              "age_s": 0.03, "bridged": False},
                       "swing_offset_m": [0.01, -0.02], "swing_source": "vision",
                       "events": [], "last_event": "",
                       "pose_ned_m": [0.0, 0.0, -1.8], "fc_armed": True}),
    ("control/state", {"mode": "manual", "armed": False, "setpoint_ned_m": None,
                       "rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1000,
                                 "aux": {}},
                       "flags": ["pose_stale"], "swing": None, "swing_offset_m": [0.0, 0.0],
                       "swing_source": "none",
                       "events": [{"kind": "mode", "old": "position_hold", "new": "manual",
                                   "cause": "bus", "t_ns": 5}],
                       "last_event": "", "pose_ned_m": None, "fc_armed": None}),
    ("control/mode", {"mode": "swing_free_trajectory"}),
    ("control/setpoint", {"pos_ned_m": [1.0, 0.0, -1.8]}),
    ("control/setpoint", {"pos_ned_m": [1.0, 0.0, -1.8], "yaw_rad": 0.5}),
    ("control/trajectory", {"kind": "circle", "center_ned_m": [0.0, 0.0, -1.8], "size_m": 1.0,
                            "period_s": 8.0, "swing_free": True}),
    ("control/arm", {"arm": True}),
    ("control/manual", {"rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1100}}),
    ("control/manual", {"rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1100,
                                  "aux": [1800, 1000]}}),
    ("config/detect", {"hsv_lo": [0, 0, 0], "hsv_hi": [179, 255, 60], "min_area_px": 40}),
]  # fmt: skip


def _golden() -> list[tuple[str, bytes]]:
    lines = [json.loads(line) for line in GOLDEN.read_text().splitlines()]
    return [(g["topic"], g["payload"].encode()) for g in lines]


def test_every_json_topic_has_a_case_and_a_type():
    json_topics = {n for n, t in topics.TOPICS.items() if t.json}
    assert {topic for topic, _ in WIRE_CASES} == json_topics
    assert all(
        t.type is not None for n, t in topics.TOPICS.items() if t.json and n != "config/detect"
    )


@pytest.mark.parametrize("i", range(len(WIRE_CASES)))
def test_typed_messages_encode_to_the_golden_bytes(i):
    topic, fields = WIRE_CASES[i]
    g_topic, payload = _golden()[i]
    assert g_topic == topic
    msg = topics.message(topic, fields)
    assert topics.encode(topic, msg, t_ns=1000 + i) == payload
    back = topics.decode(topic, payload)
    if isinstance(msg, dict):  # config/detect: checked by the config, not the schema
        assert {k: v for k, v in back.items() if k not in ("schema", "t_ns")} == msg
    else:
        assert back == msgspec.structs.replace(msg, t_ns=1000 + i)


def test_decode_returns_the_topic_type_and_ignores_unknown_fields():
    payload = b'{"schema":1,"t_ns":5,"roll_rad":0.1,"pitch_rad":0,"yaw_rad":1,"new_field":[1]}'
    msg = topics.decode("vehicle/attitude", payload)
    assert isinstance(msg, schema.VehicleAttitude)
    assert (msg.t_ns, msg.roll_rad, msg.pitch_rad, msg.yaw_rad) == (5, 0.1, 0.0, 1.0)


@pytest.mark.parametrize(
    "topic, payload, reason",
    [
        ("vehicle/attitude", b"{not json", "bad_json"),
        ("vehicle/attitude", b"[1, 2]", "not_object"),
        ("vehicle/attitude", b'{"schema":2,"t_ns":1,"roll_rad":0,"pitch_rad":0,"yaw_rad":0}', "bad_schema"),
        ("vehicle/attitude", b'{"schema":1,"roll_rad":0,"pitch_rad":0,"yaw_rad":0}', "missing_field"),
        ("vehicle/attitude", b'{"schema":1,"t_ns":1,"roll_rad":0,"pitch_rad":0}', "missing_field"),
        ("vehicle/attitude", b'{"schema":1,"t_ns":1,"roll_rad":NaN,"pitch_rad":0,"yaw_rad":0}', "not_finite"),
        ("vehicle/attitude", b'{"schema":1,"t_ns":1,"roll_rad":true,"pitch_rad":0,"yaw_rad":0}', "bad_type"),
        ("load", b'{"schema":1,"t_ns":1,"seq":1,"t_capture_ns":1,"valid":true,"pixel":[1],'
                 b'"area_px":1,"load_ned_m":null,"swing_rad":null,"latency_ms":1}', "bad_type"),
        ("control/mode", b'{"schema":1,"t_ns":1,"mode":"hover"}', "bad_type"),
        ("control/trajectory", b'{"schema":1,"t_ns":1,"kind":"spiral","center_ned_m":[0,0,0],'
                               b'"size_m":1,"period_s":1,"swing_free":true}', "bad_type"),
    ],
)  # fmt: skip
def test_bad_messages_are_refused_with_a_reason(topic, payload, reason):
    with pytest.raises(topics.MessageError) as e:
        topics.decode(topic, payload)
    assert e.value.reason == reason


def test_encode_refuses_nan_and_another_topics_type():
    with pytest.raises(topics.MessageError) as e:
        topics.encode(
            "vehicle/attitude",
            schema.VehicleAttitude(roll_rad=float("nan"), pitch_rad=0, yaw_rad=0),
        )
    assert e.value.reason == "not_finite"
    with pytest.raises(topics.MessageError) as e:
        topics.encode("vehicle/pose", schema.VehicleAttitude(roll_rad=0, pitch_rad=0, yaw_rad=0))
    assert e.value.reason == "bad_type"


def test_required_fields_are_the_ones_without_a_default():
    assert topics.TOPICS["load"].required == (
        "seq", "t_capture_ns", "valid", "pixel", "area_px", "load_ned_m", "swing_rad", "latency_ms"
    )  # fmt: skip
    assert topics.TOPICS["vehicle/pose"].required == ("pos_ned_m", "yaw_rad")
    assert topics.TOPICS["control/mode"].required == ("mode",)
