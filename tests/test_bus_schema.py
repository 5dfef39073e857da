"""The typed schema keeps the wire as it was (schema 1): golden bytes per topic. The first
golden was written by the dict encoder the schema replaced; ``make golden`` rewrites it."""

from __future__ import annotations

import json

import msgspec
import pytest

from loadcam import schema
from loadcam.bus import topics
from loadcam.tools.wire_golden import GOLDEN, WIRE_CASES, t_ns_of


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
    assert topics.encode(topic, msg, t_ns=t_ns_of(i)) == payload
    back = topics.decode(topic, payload)
    if isinstance(msg, dict):  # config/detect: checked by the config, not the schema
        assert {k: v for k, v in back.items() if k not in ("schema", "t_ns")} == msg
    else:
        assert back == msgspec.structs.replace(msg, t_ns=t_ns_of(i))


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


def test_topic_rates_follow_the_config():
    from loadcam.bus.session import LatestSlot
    from loadcam.config import Config, from_dict

    cfg = from_dict(Config, {"camera": {"fps": 60.0}, "bus": {"status_hz": 5.0}})
    rates = topics.rates(cfg)
    assert rates["load"] == 60.0 and rates["status"] == 5.0
    assert rates["control/state"] == cfg.control.state_hz
    assert topics.rates(Config())["load"] == 30.0
    assert topics.stale_after_s("status", cfg) == pytest.approx(0.6)
    assert topics.stale_after_s("control/mode", cfg) == float("inf")
    assert LatestSlot("load", rate_hz=rates["load"]).stale_after_s == pytest.approx(0.05)
