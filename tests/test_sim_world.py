"""The simulated world with its real parts: the simulated flight controller served over TCP
loopback and flown with real MSP bytes (MspClient as the pilot), real Zenoh on loopback
carrying the pose, the truth and the rendered JPEG camera frames."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Iterator
from typing import Any

import cv2
import numpy as np
import pytest
from conftest import free_port

from loadcam.bus.session import Bus, open_session
from loadcam.config import Config, from_dict
from loadcam.msp import MspClient, RcCommand
from loadcam.sim.camera import RenderProcess
from loadcam.sim.fc import SimFlightController
from loadcam.sim.world import World

ARM = 1800


class Rig:
    def __init__(self, cfg: Config | None = None) -> None:
        self.cfg = cfg or Config()
        self.fc = SimFlightController(rcmap=self.cfg.control.rcmap)
        self.fc_port = self.fc.serve_tcp("127.0.0.1", 0)
        ep = f"tcp/127.0.0.1:{free_port()}"
        self.bus = Bus(open_session(self.cfg.bus, listen=[ep], connect=[]), "sim1")
        self.ground = Bus(
            open_session(self.cfg.bus, listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[ep]),
            "sim1",
        )
        self.pose = self.ground.latest("vehicle/pose")
        self.truth = self.ground.latest("sim/truth")
        self.frames: list[tuple[int, bytes, bytes | None]] = []
        self._lock = threading.Lock()
        self.ground.subscribe_raw("loadcam/sim1/camera/frame", self._on_frame)
        self.camera = RenderProcess(self.cfg)
        self.world = World(self.cfg, self.fc, self.bus, camera=self.camera, held_at_start=True)
        self.pilot = MspClient(f"tcp://127.0.0.1:{self.fc_port}", timeout_s=0.2, retries=2)

    def _on_frame(self, sample: Any) -> None:
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self._lock:
            self.frames.append((time.monotonic_ns(), sample.payload.to_bytes(), att))

    def fly(self, rc: RcCommand, seconds: float) -> None:
        """Send RC at ~50 Hz for ``seconds`` of simulated time."""
        end = self.world.t_s + seconds
        while self.world.t_s < end:
            self.pilot.cycle(rc)
            time.sleep(0.02)

    def close(self) -> None:
        self.world.stop()
        self.camera.close()
        self.pilot.close()
        self.ground.close()
        self.bus.close()
        self.fc.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    r.world.start()
    try:
        yield r
    finally:
        r.close()


def test_armed_over_msp_hover_holds_and_pitch_forward_flies_north(rig: Rig) -> None:
    rig.fly(RcCommand(1500, 1500, 1500, 1000, (ARM,)), 0.5)
    assert rig.fc.armed
    rig.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 0.3)  # spin up on the stand
    rig.world.controls.held = False
    rig.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 1.0)
    s, _ = rig.world.snapshot()
    assert np.allclose(s.vehicle_pos, [0.0, 0.0, -1.8], atol=0.02)
    # what the FC reports over MSP is the simulated vehicle
    assert rig.pilot.altitude().altitude_cm == pytest.approx(180, abs=2)
    pose = rig.pose.get()
    assert pose is not None and pose.pos_ned_m[2] == pytest.approx(-1.8, abs=0.02)
    rig.fly(RcCommand(1500, 1600, 1500, 1380, (ARM,)), 1.0)  # pitch stick high: forward
    s, _ = rig.world.snapshot()
    assert s.vehicle_vel[0] > 0.3
    att = rig.pilot.attitude_loadcam()
    assert att.pitch < -0.05  # nose down, in loadcam's convention, through the MSP edge
    truth = rig.truth.get()
    assert truth is not None and truth.vehicle_vel_ned_m_s[0] > 0.3
    assert truth.armed is True and truth.held is False
    # the load lags behind: it hangs south of the attachment point (negative about-east)
    assert truth.swing_rad[1] < 0


def test_a_wrong_fc_horizon_holds_the_wrong_attitude_and_reports_it_level() -> None:
    """sim.fc_horizon_error_deg: the FC's estimate is 5° right-wing-down of the truth, so
    with the sticks centred angle mode holds the vehicle 5° left (it flies west) while MSP
    says it is level."""
    cfg = from_dict(Config, {"sim": {"fc_horizon_error_deg": [5.0, 0.0]}})
    r = Rig(cfg)
    r.world.start()
    try:
        r.fly(RcCommand(1500, 1500, 1500, 1000, (ARM,)), 0.5)
        r.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 0.3)
        r.world.controls.held = False
        r.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 1.0)
        s, _ = r.world.snapshot()
        assert math.degrees(s.attitude[0]) == pytest.approx(-5.0, abs=0.7)
        assert s.vehicle_vel[1] < -0.3  # west
        assert math.degrees(r.pilot.attitude_loadcam().roll) == pytest.approx(0.0, abs=0.7)
    finally:
        r.close()


def test_camera_frames_are_rendered_jpegs_published_after_the_latency(rig: Rig) -> None:
    for _ in range(10):  # the render process takes a moment to start
        rig.fly(RcCommand(1500, 1500, 1500, 1000, ()), 1.0)
        with rig._lock:
            frames = list(rig.frames)
        if len(frames) >= 10:
            break
    assert len(frames) >= 10
    _t_rx, payload, attachment = frames[-1]
    image = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (480, 640, 3)
    assert attachment is not None
    meta = json.loads(attachment)
    assert set(meta) >= {"seq", "t_capture_ns", "attitude_rad", "gimbal_rad"}
    # published no earlier than capture + camera.latency_ms (40 ms)
    assert all(t - json.loads(a or b"{}")["t_capture_ns"] >= 40e6 for t, _, a in frames)
    seqs = [json.loads(a or b"{}")["seq"] for _, _, a in frames]
    assert seqs == sorted(seqs)
    # the load is in the picture: a dark round blob near the centre (level, no swing)
    dark = (cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) < 50).astype(np.uint8)
    ys, xs = np.nonzero(dark)
    assert len(xs) > 100
    assert abs(np.median(xs) - 319.5) < 10 and abs(np.median(ys) - 239.5) < 10


def test_rc_silence_fails_safe_and_the_vehicle_falls(rig: Rig) -> None:
    rig.fly(RcCommand(1500, 1500, 1500, 1000, (ARM,)), 0.5)
    rig.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 0.3)
    rig.world.controls.held = False
    rig.fly(RcCommand(1500, 1500, 1500, 1360, (ARM,)), 0.3)
    assert rig.fc.armed
    rig.world.wait_until(rig.world.t_s + 3.0)  # no RC: RX lost, failsafe after 1.5 s
    s, info = rig.world.snapshot()
    assert rig.world.failsafe and not rig.world.armed
    assert s.thrust_n < 0.5
    assert s.vehicle_pos[2] == -rig.cfg.sim.gear_height_m and info.ground_contact
