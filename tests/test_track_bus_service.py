"""TrackService in-process: attitude interpolation and staleness, preview only while
subscribed, status contents, the zenoh:KEY source (real Zenoh on loopback)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import free_port
from hypothesis import given
from hypothesis import strategies as st

from loadcam.bus.session import Bus, open_session
from loadcam.capture import SourceError, open_source
from loadcam.capture.files import FolderSource
from loadcam.capture.zenoh_source import (
    MAX_PAYLOAD_BYTES,
    frame_from_sample,
    open_zenoh_source,
    parse_attachment,
)
from loadcam.config import BusConfig, CameraConfig, load_config
from loadcam.schema import Load
from loadcam.track.pipeline import Tracker
from loadcam.track.service import (
    AttitudeHistory,
    TrackService,
    interpolate_attitude,
    percentile,
    render_preview,
)
from loadcam.types import Attitude, Frame

ROOT = Path(__file__).resolve().parents[1]
SWING = ROOT / "recorded_frames" / "swing"
MS = 1_000_000


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


# --------------------------------------------------------------------------- pure parts


def test_interpolation_between_samples_and_yaw_wrap():
    s = [(0, 0.0, 0.0, 3.0), (10 * MS, 0.2, -0.1, -3.0)]
    a = interpolate_attitude(s, 5 * MS, 30 * MS)
    assert a is not None
    assert a.roll == pytest.approx(0.1) and a.pitch == pytest.approx(-0.05)
    # 3.0 -> -3.0 the short way is through pi, not through 0.
    assert abs(abs(a.yaw) - (3.0 + (2 * math.pi - 6.0) / 2)) < 1e-9
    assert interpolate_attitude(s, 0, 30 * MS) == Attitude(0.0, 0.0, 3.0)


@pytest.mark.parametrize(
    "t_ms, expect",
    [
        (40, 0.2),  # 30 ms after the newest: held
        (41, None),  # beyond 3 periods: stale
        (-30, 0.0),  # before the oldest, within 3 periods
        (-31, None),
    ],
)
def test_staleness_is_three_periods(t_ms, expect):
    s = [(0, 0.0, 0.0, 0.0), (10 * MS, 0.2, 0.0, 0.0)]
    a = interpolate_attitude(s, t_ms * MS, 30 * MS)
    if expect is None:
        assert a is None
    else:
        assert a is not None and a.roll == pytest.approx(expect)


def test_a_hole_in_the_history_is_not_bridged():
    s = [(0, 0.0, 0.0, 0.0), (100 * MS, 1.0, 0.0, 0.0)]
    assert interpolate_attitude(s, 50 * MS, 30 * MS) is None  # 50 ms from either side
    near = interpolate_attitude(s, 80 * MS, 30 * MS)
    assert near is not None and near.roll == 1.0  # the nearest, within 3 periods
    assert interpolate_attitude([], 0, 30 * MS) is None


@given(st.floats(-3.1, 3.1), st.floats(-3.1, 3.1), st.floats(0.0, 1.0, allow_nan=False))
def test_interpolated_yaw_stays_between_on_the_short_arc(y0, y1, f):
    s = [(0, 0.0, 0.0, y0), (10 * MS, 0.0, 0.0, y1)]
    a = interpolate_attitude(s, round(f * 10 * MS), 30 * MS)
    assert a is not None and -math.pi <= a.yaw < math.pi
    d_total = (y1 - y0 + math.pi) % (2 * math.pi) - math.pi
    d_part = (a.yaw - y0 + math.pi) % (2 * math.pi) - math.pi
    assert abs(d_part) <= abs(d_total) + 1e-6


def test_history_ignores_out_of_order():
    h = AttitudeHistory()
    h.add(10, 0.1, 0, 0)
    h.add(5, 0.5, 0, 0)
    assert h.received == 1 and h.out_of_order == 1 and h.newest_ns() == 10


def test_percentile_nearest_rank():
    assert percentile([], 50) is None
    assert percentile(range(1, 101), 50) == 50 and percentile(range(1, 101), 99) == 99
    assert percentile([3.0], 99) == 3.0


def test_preview_is_a_small_jpeg_with_the_detection():
    cfg = load_config(SWING / "config.yaml")
    src = open_source(f"frames:{SWING}", cfg)
    frame = next(iter(src))
    src.close()
    msg = Tracker(cfg).process(frame)
    jpeg = render_preview(frame.image, cfg.detect, msg)
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (240, 320, 3)
    assert len(jpeg) < 40_000
    if msg.valid:
        u, v = (round(c / 2) for c in msg.pixel)
        patch = img[max(v - 12, 0) : v + 12, max(u - 12, 0) : u + 12]
        green = (patch[..., 1] > 180) & (patch[..., 0] < 110) & (patch[..., 2] < 110)
        assert green.any()  # the marker is drawn where the load is


# --------------------------------------------------------------------------- the zenoh source


def _jpeg(value: int = 128) -> bytes:
    ok, buf = cv2.imencode(".png", np.full((24, 32, 3), value, np.uint8))
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize(
    "payload, attachment, reason",
    [
        (b"junk", b'{"seq": 1, "t_capture_ns": 2}', "bad_image"),
        (b"", b'{"seq": 1, "t_capture_ns": 2}', "bad_image"),
        (_jpeg(), None, "bad_attachment"),
        (_jpeg(), b"{", "bad_attachment"),
        (_jpeg(), b"[1]", "bad_attachment"),
        (_jpeg(), b'{"seq": 1}', "bad_attachment"),
        (_jpeg(), b'{"seq": "1", "t_capture_ns": 2}', "bad_attachment"),
        (_jpeg(), b'{"seq": true, "t_capture_ns": 2}', "bad_attachment"),
        (_jpeg(), b'{"seq": 1, "t_capture_ns": 2, "attitude_rad": [0, 0]}', "bad_attachment"),
        (_jpeg(), b'{"seq": 1, "t_capture_ns": 2, "gimbal_rad": [0, NaN]}', "bad_attachment"),
    ],
)
def test_malformed_frames_name_their_reason(payload, attachment, reason):
    with pytest.raises(ValueError) as exc:
        frame_from_sample(payload, attachment, "k")
    assert exc.value.args[0] == reason


def test_frames_of_another_size_or_too_big_are_refused():
    meta = b'{"seq": 1, "t_capture_ns": 2}'
    assert frame_from_sample(_jpeg(), meta, "k", (32, 24)).image.shape == (24, 32, 3)
    with pytest.raises(ValueError) as exc:
        frame_from_sample(_jpeg(), meta, "k", (640, 480))
    assert exc.value.args[0] == "wrong_size" and "32x24" in exc.value.args[1]
    with pytest.raises(ValueError) as exc:
        frame_from_sample(b"\0" * (MAX_PAYLOAD_BYTES + 1), meta, "k")
    assert exc.value.args[0] == "too_big"


def test_good_frame_carries_its_metadata():
    att = b'{"seq": 7, "t_capture_ns": 99, "attitude_rad": [0.1, 0.2, 0.3], "gimbal_rad": [0, 1]}'
    f = frame_from_sample(_jpeg(200), att, "k")
    assert f.seq == 7 and f.t_capture_ns == 99 and f.image.shape == (24, 32, 3)
    assert f.attitude == Attitude(0.1, 0.2, 0.3) and f.gimbal_rad == (0.0, 1.0)
    assert parse_attachment(b'{"seq": 0, "t_capture_ns": 0, "extra": "ignored"}')["seq"] == 0


@pytest.mark.parametrize(
    "spec, needle",
    [
        ("zenoh:", "needs a key|unknown source"),
        ("zenoh:a/b?idle_s=x", "idle_s must be a number"),
        ("zenoh:a/b?idle_s=-1", "idle_s must be > 0"),
        ("zenoh:a/b?speed=1", "unknown option"),
    ],
)
def test_bad_zenoh_specs(spec, needle):
    cfg = load_config(None)
    with pytest.raises(SourceError, match=needle):
        open_source(spec, cfg)


def test_zenoh_source_keeps_the_newest_skips_bad_and_ends_when_idle():
    port = free_port()
    cfg = replace(load_config(None), camera=CameraConfig(image_size=[32, 24]))
    cam = Bus(open_session(BusConfig(listen=[ep(port)])), "sim1")
    errors: list[str] = []
    src = open_zenoh_source(
        "loadcam/sim1/camera/frame?idle_s=1.0",
        cfg,
        bus=Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "sim1"),
        on_error=errors.append,
    )
    try:
        # Wait until the subscription is through.
        it = iter(src)
        meta = json.dumps({"seq": 0, "t_capture_ns": 1}).encode()
        deadline = time.monotonic() + 5
        while src._pending is None and time.monotonic() < deadline:
            cam.put_raw("camera/frame", _jpeg(), meta)
            time.sleep(0.05)
        first = next(it)
        assert first.seq == 0
        # A burst while the consumer is busy: only the newest is delivered.
        for seq in range(1, 6):
            cam.put_raw(
                "camera/frame", _jpeg(), json.dumps({"seq": seq, "t_capture_ns": seq}).encode()
            )
        time.sleep(0.3)
        newest = next(it)
        assert newest.seq == 5 and src.superseded >= 4
        cam.put_raw("camera/frame", b"junk", meta)
        time.sleep(0.1)
        cam.put_raw("camera/frame", _jpeg(), json.dumps({"seq": 9, "t_capture_ns": 9}).encode())
        rest = list(it)  # ends after 1 s without frames
        assert [f.seq for f in rest][-1] == 9
        assert src.state == "ended"
        assert src.counters["errors"].get("bad_image", 0) + src.superseded >= 5
        assert all("zenoh:loadcam/sim1/camera/frame" in e for e in errors)
    finally:
        src.close()
        src._bus.close()
        cam.close()


# --------------------------------------------------------------------------- the service


@pytest.fixture
def service_pair():
    port = free_port()
    cfg = load_config(SWING / "config.yaml")
    track_bus = Bus(open_session(BusConfig(listen=[ep(port)])), "sim1")
    ground = Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "sim1")
    svc = TrackService(cfg, track_bus, Tracker(cfg, live=True), preview_hz=50.0)
    yield cfg, svc, ground
    svc.stop()
    ground.close()
    track_bus.close()


def _frames(cfg, n):
    src = open_source(f"frames:{SWING}", cfg)
    out = []
    for f in src:
        out.append(f)
        if len(out) == n:
            break
    src.close()
    return out


def test_attitude_from_the_bus_is_interpolated_to_capture_time(service_pair):
    cfg, svc, ground = service_pair
    base = time.monotonic_ns()
    k = 0  # sample k: t = base + k * 10 ms, roll = 0.01 * k rad

    def feed() -> None:
        nonlocal k
        t = base + k * 10 * MS
        ground.publish(
            "vehicle/attitude", {"roll_rad": 0.01 * k, "pitch_rad": 0.0, "yaw_rad": 0.0}, t_ns=t
        )
        k += 1

    # Feed attitude at 100 Hz until the service has some: what is published before the
    # route to its subscriber exists is lost (on a busy host that can be several samples).
    deadline = time.monotonic() + 10
    while svc.attitude.received < 1 and time.monotonic() < deadline:
        feed()
        time.sleep(0.01)
    assert svc.attitude.received >= 1
    k0 = k  # from here on every sample arrives: three more, then wait for the last one
    for _ in range(3):
        feed()
        time.sleep(0.01)
    deadline = time.monotonic() + 10
    while svc.attitude.newest_ns() != base + (k - 1) * 10 * MS and time.monotonic() < deadline:
        time.sleep(0.01)
    assert svc.attitude.newest_ns() == base + (k - 1) * 10 * MS
    rec = _frames(cfg, 1)[0]
    # A live frame without its own attitude, captured between samples k0+1 and k0+2.
    frame = Frame(rec.image, 1, base + (k0 + 1) * 10 * MS + 5 * MS)
    att, stale = svc.attitude_for(frame)
    assert not stale and att is not None and att.roll == pytest.approx(0.01 * (k0 + 1.5))
    msg = svc.handle(frame)
    assert msg.attitude_stale is False
    # Captured long after the newest sample: level and stale.
    late = Frame(rec.image, 2, base + k * 10 * MS + 200 * MS)
    assert svc.attitude_for(late) == (None, True)
    assert svc.handle(late).attitude_stale is True
    # A frame with its own attitude keeps it.
    assert svc.attitude_for(rec) == (None, False)


def test_preview_only_while_subscribed_and_status(service_pair):
    cfg, svc, ground = service_pair
    frames = _frames(cfg, 40)
    for f in frames[:10]:
        svc.handle(f)
    assert svc.counters.get("previews", 0) == 0  # nobody watches
    previews = ground.queue("preview", maxsize=50)
    assert svc.preview_flag is not None and svc.preview_flag.wait(5.0)
    for f in frames[10:40]:
        svc.handle(f)
        time.sleep(0.025)
    item = previews.get(5.0)
    assert item is not None and item.payload is not None
    img = cv2.imdecode(np.frombuffer(item.payload, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[1] == 320
    assert svc.counters["previews"] >= 2
    st_fields = svc.status_fields()
    assert st_fields.process == "track" and st_fields.state == "running"
    assert st_fields.counters["frames"] == 40 and st_fields.counters["previews"] >= 2
    assert st_fields.fps > 0 and 0.0 <= st_fields.detection_rate <= 1.0
    svc.stats.last_frame_ns = time.monotonic_ns() - 2_000_000_000
    assert svc.status_fields().state == "no_frames"


def test_status_keeps_coming_without_frames(service_pair):
    _cfg, svc, ground = service_pair
    status = ground.queue("status", maxsize=20)
    svc.start()
    got = [status.get(3.0) for _ in range(2)]
    assert all(g is not None for g in got)
    assert got[-1].msg.state == "starting"


def test_track_loop_on_a_fake_clock():
    """The tracker's loop body without a bus: loads and status out through in-memory ports,
    the status states follow the injected clock (no frames for 1 s: no_frames)."""
    from loadcam.control.loop import MemoryPorts
    from loadcam.track.service import TrackLoop

    cfg = load_config(SWING / "config.yaml")
    now = [10**12]
    ports = MemoryPorts()
    loop = TrackLoop(cfg, Tracker(cfg), ports, clock=lambda: now[0], preview_hz=0.0)
    assert loop.status_fields().state == "starting"
    with FolderSource(SWING) as src:
        for frame, _ in zip(src, range(10), strict=False):
            msg = loop.handle(frame)
            now[0] += 33_000_000
    assert isinstance(ports.sent["load"], Load) and ports.sent["load"].seq == msg.seq
    loop.publish_status()
    status = ports.sent["status"]
    assert status.process == "track" and status.state == "running"
    assert status.counters["frames"] == 10 and status.fps == pytest.approx(1e9 / 33e6, rel=1e-6)
    now[0] += 1_100_000_000
    assert loop.status_fields().state == "no_frames"
