"""The Zenoh bus: real peer sessions on loopback, free ports."""

from __future__ import annotations

import argparse
import json
import threading
import time

import pytest
import zenoh
from conftest import free_port

from loadcam.bus import topics
from loadcam.bus.session import (
    Bus,
    BusError,
    LatestSlot,
    MessageQueue,
    Received,
    add_bus_arguments,
    build_config,
    config_from_args,
    open_session,
)
from loadcam.config import BusConfig, Config
from loadcam.schema import VehicleAttitude

ATT = {"roll_rad": 0.1, "pitch_rad": -0.2, "yaw_rad": 3.0}


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


@pytest.fixture
def pair():
    """A listening bus and a connecting bus for vehicle v1, connected."""
    port = free_port()
    a = Bus(open_session(BusConfig(listen=[ep(port)])), "v1")
    b = Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "v1")
    yield a, b
    b.close()
    a.close()


def wait_until(pred, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def publish_until(
    bus: Bus, topic: str, fields: dict, slot: LatestSlot, timeout_s: float = 5.0, vehicle_id=None
):
    """Publish repeatedly until the slot holds a message (the link may still be forming)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        bus.publish(topic, fields, vehicle_id=vehicle_id)
        got = slot.wait(0.1)
        if got is not None:
            return got
    return None


def test_publish_latest_age_and_staleness(pair):
    a, b = pair
    slot = b.latest("vehicle/attitude")
    assert slot.get() is None and slot.age_s() == float("inf") and slot.is_stale()
    got = publish_until(a, "vehicle/attitude", ATT, slot)
    assert got is not None and got.vehicle_id == "v1" and got.topic == "vehicle/attitude"
    msg = slot.get()
    assert isinstance(msg, VehicleAttitude) and msg.roll_rad == 0.1 and msg.t_ns > 0
    assert 0 <= slot.age_s() < slot.stale_after_s
    # Stale is judged from the topic table: 3 periods of 100 Hz.
    assert slot.stale_after_s == pytest.approx(0.03)
    assert slot.is_stale(now=got.t_rx_ns + int(0.031e9))
    assert not slot.is_stale(now=got.t_rx_ns + int(0.029e9))


def test_other_vehicle_is_not_mixed_in(pair):
    a, b = pair
    mine = b.latest("vehicle/attitude")
    other = b.latest("vehicle/attitude", vehicle_id="v2")
    assert publish_until(a, "vehicle/attitude", ATT, mine) is not None
    assert other.get() is None
    assert (
        publish_until(a, "vehicle/attitude", {**ATT, "yaw_rad": 1.0}, other, vehicle_id="v2")
        is not None
    )
    assert other.get().yaw_rad == 1.0


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"not json", "bad_json"),
        (b"\xff\xfe", "bad_json"),
        (b"[1, 2]", "not_object"),
        (b'{"schema": 2, "t_ns": 1, "roll_rad": 0, "pitch_rad": 0, "yaw_rad": 0}', "bad_schema"),
        (b'{"t_ns": 1, "roll_rad": 0, "pitch_rad": 0, "yaw_rad": 0}', "bad_schema"),
        (b'{"schema": 1, "roll_rad": 0, "pitch_rad": 0, "yaw_rad": 0}', "missing_field"),
        (b'{"schema": 1, "t_ns": 1, "roll_rad": 0, "pitch_rad": 0}', "missing_field"),
        (b'{"schema": 1, "t_ns": 1, "roll_rad": NaN, "pitch_rad": 0, "yaw_rad": 0}', "not_finite"),
        (b'{"schema": 1, "t_ns": 1, "roll_rad": "0", "pitch_rad": 0, "yaw_rad": 0}', "bad_type"),
        (b'{"schema": 1, "t_ns": 1, "roll_rad": true, "pitch_rad": 0, "yaw_rad": 0}', "bad_type"),
        (b"", "bad_json"),
    ],
)
def test_malformed_messages_are_dropped_and_counted(pair, payload, reason):
    a, b = pair
    slot = b.latest("vehicle/attitude")
    assert publish_until(a, "vehicle/attitude", ATT, slot) is not None
    before = slot.count
    # Blocking, not the stream's drop-under-congestion: on a busy host the sender thread can
    # lag and a lone dropped put would never be counted (the check is: exactly once).
    bad = a.session.declare_publisher(
        a.key("vehicle/attitude"),
        congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
    )
    assert wait_until(lambda: bad.matching_status.matching, 10.0)  # b's subscriber is known
    bad.put(payload)
    assert wait_until(lambda: b.counters.snapshot()["dropped"].get(reason, 0) == 1, 10.0), (
        b.counters.snapshot()
    )
    assert slot.count == before  # the bad one never reached the slot
    assert b.counters.snapshot()["last_error"].startswith(reason)
    # ...and the bus keeps working.
    assert publish_until(a, "vehicle/attitude", ATT, slot) is not None


def test_bad_vehicle_id_on_pattern_subscription(pair):
    a, b = pair
    q = b.subscribe_pattern()
    good = topics.encode("vehicle/attitude", ATT)
    assert wait_until(lambda: a.session.put("loadcam/v1/vehicle/attitude", good) or len(q) >= 1)
    q.drain()
    a.session.put("loadcam/Bad Id/load", b"{}")
    a.session.put("loadcam/v1/no_such_topic", b"{}")
    a.session.put("loadcam/v1/vehicle/attitude", good)
    dropped = b.counters.snapshot()["dropped"]
    assert wait_until(
        lambda: (
            b.counters.snapshot()["dropped"].get("bad_vehicle_id", 0) == 1
            and b.counters.snapshot()["dropped"].get("unknown_topic", 0) == 1
        )
    ), dropped
    item = q.get(0.1)
    assert item is not None and item.topic == "vehicle/attitude"


def test_binary_topics_keep_payload_and_attachment(pair):
    a, b = pair
    q = b.queue("camera/frame", maxsize=4)
    deadline = time.monotonic() + 5
    got = None
    while got is None and time.monotonic() < deadline:
        a.put_raw("camera/frame", b"\x89PNG...", attachment=b'{"seq": 3}')
        got = q.get(0.1)
    assert got is not None and got.payload == b"\x89PNG..." and got.attachment == b'{"seq": 3}'
    assert got.msg is None


def test_queue_is_bounded_and_drops_oldest():
    from loadcam.bus.session import Counters

    counters = Counters()
    q = MessageQueue(3, counters)
    for i in range(5):
        q.put(Received("k", "v1", "control/mode", i, {"i": i}))
    assert [it.msg["i"] for it in q.drain()] == [2, 3, 4]  # type: ignore[index]
    assert counters.snapshot()["dropped"] == {"queue_full": 2}
    assert q.get(0.01) is None
    with pytest.raises(ValueError):
        MessageQueue(0, counters)


def test_query_reply_round_trip(pair):
    a, b = pair
    inbox = a.queryable("config/detect")
    stop = threading.Event()
    seen: list[bytes | None] = []

    def answer(payload: bytes | None) -> bytes:
        seen.append(payload)
        if payload == b"bad":
            raise topics.MessageError("bad_json", "refused")
        return topics.encode("config/detect", {"echo": (payload or b"").decode()})

    def serve() -> None:
        while not stop.is_set():
            inbox.poll(answer)
            time.sleep(0.01)

    t = threading.Thread(target=serve)
    t.start()
    try:
        assert wait_until(lambda: bool(b.get("config/detect", timeout_s=0.5)))
        replies = b.get("config/detect", payload=b"hello", timeout_s=2.0)
        assert [r["echo"] for r in replies] == ["hello"]
        assert b.get("config/detect", payload=b"bad", timeout_s=2.0) == []
        assert b.counters.snapshot()["dropped"].get("reply_error") == 1
        assert a.counters.snapshot()["dropped"].get("bad_json") == 1
    finally:
        stop.set()
        t.join()


def test_matching_flag_follows_subscribers(pair):
    a, b = pair
    flag = a.matching("preview")
    assert not flag
    slot = b.latest("preview")
    assert flag.wait(5.0)
    b.close()
    assert wait_until(lambda: not flag)
    assert slot.get() is None


def test_start_order_does_not_matter():
    """The connecting side starts first; the listener appears later; data flows."""
    port = free_port()
    b = Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "v1")
    slot = b.latest("vehicle/attitude")
    time.sleep(0.3)
    a = Bus(open_session(BusConfig(listen=[ep(port)])), "v1")
    try:
        assert publish_until(a, "vehicle/attitude", ATT, slot, timeout_s=8.0) is not None
    finally:
        a.close()
        b.close()


def test_taken_listen_endpoint_joins_the_first_process():
    """Two processes with the same config on one host: the second joins the first."""
    port = free_port()
    cfg = BusConfig(listen=[ep(port)])
    a = Bus(open_session(cfg), "v1")
    b = Bus(open_session(cfg), "v1")
    c = Bus(open_session(cfg), "v1")
    try:
        slot_c = c.latest("vehicle/attitude")
        # b and c both joined a; gossip lets them talk to each other directly.
        assert publish_until(b, "vehicle/attitude", ATT, slot_c, timeout_s=8.0) is not None
    finally:
        for bus in (c, b, a):
            bus.close()


def test_close_is_clean_and_idempotent(pair):
    a, b = pair
    b.latest("load")
    b.queue("status")
    b.subscribe_pattern()
    a.publish("vehicle/attitude", ATT)
    t = threading.Thread(target=b.close)
    t.start()
    t.join(5.0)
    assert not t.is_alive()
    assert b.closed and b.session.is_closed()
    b.close()
    with pytest.raises(BusError, match="closed"):
        b.publish("vehicle/attitude", ATT)


def test_publish_refuses_bad_fields(pair):
    a, _ = pair
    with pytest.raises(topics.MessageError, match="missing_field"):
        a.publish("vehicle/attitude", {"roll_rad": 0.0})
    with pytest.raises(topics.MessageError, match="not_finite"):
        a.publish("vehicle/attitude", {**ATT, "yaw_rad": float("nan")})


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"listen": ["127.0.0.1:7447"]}, "bad Zenoh endpoint"),
        ({"connect": ["tcp/localhost"]}, "bad Zenoh endpoint"),
        ({"zenoh_config_path": "/nonexistent/z.json5"}, "does not exist"),
    ],
)
def test_bad_bus_config_is_one_line_reason(kwargs, needle):
    with pytest.raises(BusError, match=needle):
        open_session(BusConfig(listen=[]), **kwargs)


def test_zenoh_config_file_is_merged_first(tmp_path):
    port_file, port_cfg = free_port(), free_port()
    f = tmp_path / "z.json5"
    f.write_text(f'{{ // deployment file\n listen: {{ endpoints: ["{ep(port_file)}"] }},\n}}\n')
    conf, listen, connect = build_config(
        BusConfig(listen=[ep(port_cfg)], multicast_scouting=False), zenoh_config_path=f
    )
    assert listen == [ep(port_file), ep(port_cfg)] and connect == []
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("mode")) == "peer"
    bad = tmp_path / "bad.json5"
    bad.write_text("{ listen: ")
    with pytest.raises(BusError, match="not valid"):
        build_config(BusConfig(), zenoh_config_path=bad)


def test_no_listen_means_no_wildcard_listener():
    """An empty listen list must not fall back to Zenoh's default (every interface)."""
    conf, listen, _ = build_config(BusConfig(listen=[]))
    assert listen == [] and json.loads(conf.get_json("listen/endpoints")) == []


def test_cli_overrides():
    parser = argparse.ArgumentParser()
    add_bus_arguments(parser)
    args = parser.parse_args(
        [
            "--listen",
            "tcp/127.0.0.1:1234",
            "--connect",
            "tcp/127.0.0.1:1,tcp/127.0.0.1:2",
            "--vehicle",
            "d7",
        ]
    )
    cfg = config_from_args(Config(), args)
    assert cfg.bus.listen == ["tcp/127.0.0.1:1234"]
    assert cfg.bus.connect == ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]
    assert cfg.vehicle.id == "d7"
    assert config_from_args(Config(), parser.parse_args(["--listen", "none"])).bus.listen == []
    unchanged = config_from_args(Config(), parser.parse_args([]))
    assert unchanged == Config()
    for bad in (["--listen", "7447"], ["--vehicle", "Bad Id"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(bad)
        assert exc.value.code == 2


def test_send_queue_headroom_unless_the_file_sets_it(tmp_path):
    conf, _, _ = build_config(BusConfig(listen=[]))
    assert json.loads(conf.get_json("transport/link/tx/queue/size/data")) == 16
    f = tmp_path / "z.json5"
    f.write_text("{ transport: { link: { tx: { queue: { size: { data: 4 } } } } } }")
    conf, _, _ = build_config(BusConfig(listen=[]), zenoh_config_path=f)
    assert json.loads(conf.get_json("transport/link/tx/queue/size/data")) == 4
