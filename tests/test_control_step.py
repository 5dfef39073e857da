"""The loop body ``controller_step``: the mode table and its switching causes, bumpless
transfer, and every safety case (stale/invalid load, gap bridging, stale pose and pose
jumps, pilot override, lost joystick, link loss, arming, malformed input)."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from loadcam.bus import topics
from loadcam.config import Config, from_dict
from loadcam.control import inputs as inp
from loadcam.control.laws import Sticks
from loadcam.control.modes import MODE_TABLE, switch_band
from loadcam.control.step import Inputs, StepConfig, controller_step, initial_state
from loadcam.control.trajectory import TrajectorySpec
from loadcam.schema import SELECTABLE_MODES as MODES
from loadcam.types import Attitude

HERE = (0.0, 0.0, -1.5)
CIRCLE = TrajectorySpec("circle", HERE, size_m=1.0, period_s=6.0)


class Harness:
    """Runs controller_step at 100 Hz on a synthetic clock."""

    def __init__(self, estimate=None, **control):
        # the vision path alone unless ``estimate`` says otherwise (no camera-free fallback)
        estimate = {"physics": False} if estimate is None else estimate
        self.cfg = StepConfig.from_config(
            from_dict(Config, {"control": control, "estimate": estimate})
        )
        self.st = initial_state(self.cfg)
        self.t = 10_000_000_000
        self.pos = HERE
        self.pilot: inp.PilotInput | None = None
        self.out = None
        self.events = []
        self.rejects = []

    def step(self, n=1, *, pose=True, load=None, commands=(), link_ok=True, pilot=True, att=None):
        for _ in range(n):
            self.t += 10_000_000
            p = None
            if pose is True:
                p = inp.PoseSample(self.pos, (0.0, 0.0, 0.0), 0.0, self.t)
            elif isinstance(pose, tuple):
                p = inp.PoseSample(pose, (0.0, 0.0, 0.0), 0.0, self.t)
            pil = None
            if pilot and self.pilot is not None:
                pil = inp.PilotInput(self.pilot.sticks, self.pilot.aux, self.t)
            ld = load(self.t) if callable(load) else load
            self.st, self.out = controller_step(
                self.st,
                Inputs(p, ld, att or Attitude(), pil, tuple(commands), link_ok),
                self.cfg,
                self.t,
            )
            commands = ()
            self.events.extend(self.out.events)
            self.rejects.extend(self.out.rejects)
        return self.out

    def sticks(self, roll=1500, pitch=1500, yaw=1500, throttle=1360, aux=(1000, 1000)):
        self.pilot = inp.PilotInput(Sticks(roll, pitch, yaw, throttle), tuple(aux), self.t)

    def arm(self):
        self.step(commands=[inp.ArmRequest(True)])
        assert self.st.armed

    def mode_events(self):
        return [(e.old, e.new, e.cause) for e in self.events if e.kind == "mode"]


def load_at(angle_n, seq=[0]):  # noqa: B006 - a counter shared by the calls
    def make(t_ns):
        seq[0] += 1
        d = math.cos(angle_n)
        return inp.LoadSample(seq[0], t_ns - 50_000_000, True, (math.sin(angle_n), 0.0, d), t_ns)

    return make


# ----------------------------------------------------------------- the mode table


def test_mode_table_is_data_and_matches_the_topics():
    assert [m for m, s in MODE_TABLE.items() if s.selectable] == list(MODES)
    assert not MODE_TABLE["failsafe"].selectable
    assert [m for m, s in MODE_TABLE.items() if s.swing_damping] == [
        "swing_free_loiter",
        "swing_free_trajectory",
    ]
    assert not MODE_TABLE["manual"].automatic and MODE_TABLE["position_hold"].automatic
    with pytest.raises(inp.InputError) as e:
        inp.parse_mode(topics.message("control/mode", {"mode": "failsafe"}))
    assert e.value.reason == "unknown_mode"  # a mode, but not one the ground may select
    for bad in ("hover", 3, None):
        with pytest.raises(topics.MessageError) as me:
            topics.message("control/mode", {"mode": bad})
        assert me.value.reason == "bad_type"


def test_switch_bands():
    assert [switch_band(v, 3) for v in (1000, 1300, 1340, 1500, 1660, 1700, 2000)] == [
        0,
        0,
        1,
        1,
        1,
        2,
        2,
    ]


def test_starts_disarmed_in_the_initial_mode_and_never_arms_itself():
    h = Harness()
    out = h.step(300)
    assert out.mode == "position_hold" and not out.armed
    assert out.sticks == Sticks(1500, 1500, 1500, 1000) and out.aux == {5: 1000}
    h.arm()
    out = h.step()
    assert out.armed and out.aux == {5: 1800}
    assert [(e.kind, e.new, e.cause) for e in h.events] == [("arm", "true", "bus")]
    h.step(commands=[inp.ArmRequest(False)])
    assert h.out.aux == {5: 1000} and h.out.sticks.throttle_us == 1000


def test_arming_refused_without_pose():
    h = Harness()
    h.step(commands=[inp.ArmRequest(True)], pose=False)
    assert not h.st.armed and h.rejects == ["arm_needs_pose"]


def test_bus_mode_requests_and_their_checks():
    h = Harness(manual_source="bus")
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_trajectory")])
    assert h.rejects == ["mode_needs_trajectory"] and h.st.mode == "position_hold"
    h.step(commands=[inp.ModeRequest("manual")])
    assert h.rejects[-1] == "mode_needs_pilot"
    h.step(commands=[inp.TrajectoryRequest(CIRCLE), inp.ModeRequest("swing_free_trajectory")])
    assert h.st.mode == "swing_free_trajectory"
    h.sticks()
    h.step(commands=[inp.ModeRequest("manual")])
    assert h.mode_events() == [
        ("position_hold", "swing_free_trajectory", "bus"),
        ("swing_free_trajectory", "manual", "bus"),
    ]


def test_rc_mode_switch_acts_on_moves_only():
    h = Harness(mode_channel=6, manual_source="rc")
    h.sticks(aux=(1000, 1500))  # channel 6 mid: position_hold (already)
    h.step(5)
    assert h.mode_events() == []
    h.sticks(aux=(1000, 1900))
    h.step()
    assert h.st.mode == "swing_free_loiter"
    h.step(commands=[inp.ModeRequest("position_hold")])  # the ground overrides...
    h.step(20)  # ...and the switch, not moved, does not take it back
    assert h.st.mode == "position_hold"
    h.sticks(aux=(1000, 1000))
    h.step()
    assert h.mode_events() == [
        ("position_hold", "swing_free_loiter", "rc_switch"),
        ("swing_free_loiter", "position_hold", "bus"),
        ("position_hold", "manual", "rc_switch"),
    ]


def test_bumpless_transfer_from_manual():
    h = Harness(manual_source="bus", initial_mode="manual")
    h.sticks(roll=1540, pitch=1480, throttle=1420)
    h.step(10)
    h.arm()
    out = h.step(5)
    assert out.sticks == Sticks(1540, 1480, 1500, 1420)  # passthrough
    h.sticks()  # centred sticks (no override) while the ground asks for position hold
    h.pilot = inp.PilotInput(Sticks(1500, 1500, 1500, 1420), (), h.t)
    out = h.step(commands=[inp.ModeRequest("position_hold")])
    assert out.mode == "position_hold"
    assert h.st.setpoint == HERE  # holds where it is
    assert h.st.pid.axes[0].integral == 0.0 and h.st.pid.axes[1].integral == 0.0
    # the first automatic frame starts from what was being sent, not from a default
    assert abs(out.sticks.throttle_us - 1420) <= 8  # one throttle slew step at most
    assert abs(out.sticks.roll_us - 1540) <= 31  # one tilt slew step (1.8 deg) at most
    # and the preloaded height integrator keeps 1420 (the pilot's hover), not 1360
    out = h.step(100)
    assert abs(out.sticks.throttle_us - 1420) <= 2


def test_learned_hover_throttle_at_arming_and_across_a_failsafe():
    h = Harness(pose_timeout_s=0.2)
    h.step(20)
    h.arm()
    assert h.st.pid.axes[2].integral == 0.0  # the configured hover, not the idle throttle
    h.step(50)
    assert abs(h.out.sticks.throttle_us - 1360) <= 1
    # a vehicle that needs more throttle: it sinks, the integrator learns it
    for i in range(1500):
        h.step(pose=(0.0, 0.0, -1.5 + 0.1 * min(1.0, i / 100)))
    learned = h.st.pid.axes[2].integral
    assert learned < -0.1
    h.step(25, pose=False)
    assert h.out.mode == "failsafe"
    h.step(1, pose=(0.0, 0.0, -1.45))
    assert h.out.mode == "position_hold"
    assert h.st.pid.axes[2].integral == pytest.approx(learned, abs=0.05)


def test_hold_modes_share_the_setpoint_and_a_trajectory_ends_where_it_was():
    h = Harness(swing_shaper="none")  # the setpoint as sent (a shaped one moves for ~Td)
    h.arm()
    h.step(commands=[inp.SetpointRequest((1.0, 0.0, -1.5), None)])
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    assert h.st.setpoint == (1.0, 0.0, -1.5)
    h.step(commands=[inp.TrajectoryRequest(CIRCLE), inp.ModeRequest("swing_free_trajectory")])
    out = h.step()
    assert out.target.pos == pytest.approx((1.0, 0.0, -1.5), abs=1e-3)  # lead-in starts here
    h.step(400)
    last = h.st.target.pos
    h.step(commands=[inp.ModeRequest("position_hold")])
    assert h.st.setpoint == last


# ----------------------------------------------------------------- safety: the load


def test_stale_or_invalid_load_turns_the_swing_term_off_and_keeps_holding():
    # the setpoint-offset law: its offset shows the swing term (the accel law's is 0)
    h = Harness(swing_bridge_s=0.0, swing_law="offset")
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    h.step(100, load=load_at(0.2))
    assert h.out.swing is not None and h.out.swing_offset[0] > 0.05
    assert "swing_off" not in h.out.flags
    h.step(11)  # 0.11 s without load > 3 frame periods: off
    assert {"load_stale", "swing_off"} <= set(h.out.flags) and h.out.mode == "swing_free_loiter"
    h.step(200)
    assert abs(h.out.swing_offset[0]) < 1e-3  # faded out, not stepped
    invalid = inp.LoadSample(999, h.t, False, None, h.t)
    h.step(5, load=invalid)
    assert "swing_off" in h.out.flags


class Camera:
    """A tracker at ``fps``: one load message per frame (``valid`` while ``detect``), 50 ms
    after its capture; ``alive = False`` kills it (no messages at all)."""

    def __init__(self, fps=30.0, angle_n=0.1):
        self.period_ns = round(1e9 / fps)
        self.angle_n = angle_n
        self.detect = True
        self.alive = True
        self.seq = 0
        self.last: inp.LoadSample | None = None
        self.last_rx_ns: int | None = None

    def __call__(self, t_ns):
        if not self.alive:
            return self.last
        if self.last_rx_ns is None or t_ns - self.last_rx_ns >= self.period_ns:
            self.seq += 1
            self.last_rx_ns = t_ns
            load = (math.sin(self.angle_n), 0.0, math.cos(self.angle_n)) if self.detect else None
            self.last = inp.LoadSample(self.seq, t_ns - 50_000_000, self.detect, load, t_ns)
        return self.last


def test_the_filter_bridges_a_detection_gap_only_up_to_the_configured_time():
    """A detection gap: the tracker is alive and its messages keep coming (valid: false)."""
    h = Harness(swing_bridge_s=0.3)
    cam = Camera()
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    h.step(100, load=cam)
    assert h.out.swing is not None and "swing_bridged" not in h.out.flags
    cam.detect = False
    h.step(20, load=cam)  # 0.2 s without a detection: stale but bridged
    assert "load_stale" in h.out.flags and "swing_bridged" in h.out.flags
    assert "load_stream_stale" not in h.out.flags
    assert "swing_off" not in h.out.flags and h.out.swing is not None
    h.step(25, load=cam)  # 0.45 s > 0.1 + 0.3: off
    assert "swing_off" in h.out.flags and h.out.swing is None
    assert "load_stream_stale" not in h.out.flags  # the tracker is alive, nothing detected
    cam.detect = True
    h.step(5, load=cam)  # the next detection restarts the filter
    assert h.out.swing is not None and "swing_off" not in h.out.flags


@pytest.mark.parametrize("fps", [30.0, 60.0])
def test_a_dead_tracker_drops_the_swing_term_within_3_frame_periods(fps):
    """A stale stream: no load message at all. Not bridged (whatever swing_bridge_s): the
    swing term is off by the first loop after 3 frame periods of camera.fps, flagged
    load_stream_stale; the position hold, mode and arm state stay; a restarted tracker is
    used again with no manual step."""
    cfg = StepConfig.from_config(
        from_dict(
            Config,
            {
                "camera": {"fps": fps},
                "control": {"swing_bridge_s": 0.3, "swing_law": "offset"},
                "estimate": {"physics": False},  # the vision path alone
            },
        )
    )
    h = Harness(swing_bridge_s=0.3)
    h.cfg = cfg
    cam = Camera(fps)
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    h.step(150, load=cam)
    offset0 = abs(h.out.swing_offset[0])
    assert h.out.swing is not None and offset0 > 1e-3
    held = h.st.setpoint
    cam.alive = False
    last_rx = cam.last_rx_ns
    assert last_rx is not None
    limit_ns = 3 * 1e9 / fps
    off_at = None
    while off_at is None:
        out = h.step(load=cam)
        since = h.t - last_rx
        if since <= limit_ns:  # within 3 frame periods the estimate is still used
            assert out.swing is not None and "load_stream_stale" not in out.flags, since
        elif out.swing is None:
            off_at = since
        assert since <= limit_ns + 10_000_000, "not off by the first loop after 3 periods"
    assert {"load_stream_stale", "swing_off"} <= set(out.flags)
    assert "swing_bridged" not in out.flags
    assert out.mode == "swing_free_loiter" and out.armed and h.st.setpoint == held
    h.step(50, load=cam)
    assert h.out.swing is None and h.out.mode == "swing_free_loiter"
    assert abs(h.out.swing_offset[0]) < 0.1 * offset0  # faded out, not stepped
    cam.alive = True  # the tracker restarts: picked up with no manual step
    h.step(3, load=cam)
    assert h.out.swing is not None and "load_stream_stale" not in h.out.flags
    assert h.out.mode == "swing_free_loiter" and h.st.setpoint == held
    assert not [e for e in h.events if e.kind == "mode" and e.t_ns > last_rx]


def test_load_from_another_clock_is_used_at_arrival_and_counted():
    h = Harness()
    bad_clock = inp.LoadSample(1, 5, True, (0.0, 0.0, 1.0), 0)
    h.step(load=lambda t: inp.LoadSample(1, 5, True, (0.0, 0.0, 1.0), t))
    assert "load_clock" in h.rejects
    assert bad_clock.valid


# ----------------------------------------------------------------- safety: the pose


def test_stale_pose_enters_failsafe_level_hover_then_descent_and_recovers():
    h = Harness(pose_timeout_s=0.2, failsafe_hold_s=1.0, failsafe_descent_us=40)
    h.arm()
    h.step(50, pose=(0.5, 0.0, -1.5))  # hold with an error: tilted sticks
    assert h.out.sticks.pitch_us != 1500
    h.step(21, pose=False)
    assert h.out.mode == "failsafe" and h.mode_events()[-1][2] == "pose_stale"
    h.step(60, pose=False)
    s = h.out.sticks
    assert (s.roll_us, s.pitch_us, s.yaw_us) == (1500, 1500, 1500)  # level
    assert abs(s.throttle_us - 1360) <= 3  # hover (the integrator barely moved)
    h.step(100, pose=False)
    assert abs(h.out.sticks.throttle_us - 1320) <= 3  # then a slow descent
    h.step(1)
    assert h.out.mode == "position_hold" and h.mode_events()[-1][2] == "pose_restored"
    assert h.st.setpoint == HERE  # holds where it is now, bumpless


def test_a_pose_jump_is_not_followed_and_ages_into_failsafe():
    h = Harness(pose_jump_m=0.5, pose_timeout_s=0.2)
    h.arm()
    h.step(100)  # spooled up, holding
    before = h.out.sticks
    h.step(5, pose=(0.0, 0.0, -0.5))  # the mocap swapped bodies: the load's position
    assert h.rejects.count("pose_jump") == 5
    assert h.out.sticks.throttle_us == pytest.approx(before.throttle_us, abs=2)  # not followed
    h.step(20, pose=(0.0, 0.0, -0.5))
    assert h.out.mode == "failsafe"
    # on the ground the vehicle may be carried anywhere: the new position is accepted
    d = Harness(pose_jump_m=0.5)
    d.step(10)
    d.step(5, pose=(4.0, 0.0, 0.0))
    assert "pose_jump" not in d.rejects and d.st.pose.pos == (4.0, 0.0, 0.0)
    # a pose that moves continuously is accepted (no false alarm at speed)
    g = Harness(pose_jump_m=0.5)
    g.arm()
    for i in range(100):
        g.step(pose=(0.02 * i, 0.0, -1.5))  # 2 m/s, with vel 0 reported: 2 cm a step
    assert "pose_jump" not in g.rejects


# ----------------------------------------------------------------- safety: the pilot


def test_joystick_stick_movement_hands_over_to_manual():
    h = Harness(manual_source="bus", stick_deadband_us=100)
    h.sticks()
    h.arm()
    h.step(10, commands=[inp.ModeRequest("swing_free_loiter")])
    h.sticks(roll=1590)  # within the deadband
    h.step(5)
    assert h.st.mode == "swing_free_loiter"
    h.sticks(roll=1650)
    out = h.step()
    assert out.mode == "manual" and h.mode_events()[-1] == (
        "swing_free_loiter",
        "manual",
        "stick_override",
    )
    assert out.sticks.roll_us == 1650  # the pilot flies at once


def test_rc_readback_equal_to_what_was_sent_is_not_an_override():
    h = Harness(manual_source="rc")
    h.arm()
    for _ in range(50):  # MSP_RC returns the last SET_RAW_RC while the override is on
        s = h.out.sticks
        h.pilot = inp.PilotInput(s, (1800,), h.t)
        h.step(pose=(0.3, 0.0, -1.5))
    assert h.st.mode == "position_hold"
    s = h.out.sticks
    h.pilot = inp.PilotInput(Sticks(s.roll_us, s.pitch_us + 150, s.yaw_us, s.throttle_us), (), h.t)
    h.step(pose=(0.3, 0.0, -1.5))
    assert h.st.mode == "manual"


@pytest.mark.parametrize("lag", [1, 3, 9])
def test_rc_readback_of_our_own_frames_late_is_not_an_override(lag):
    """MSP_RC echoes what loadcam sent ``lag`` loops ago (the FC's RX task refreshes it at
    its own pace): a yaw step (the yaw stick jumps at once) and a 2 m position step (the
    tilt stick slews 30 µs a loop) are not the pilot. The pilot beyond the deadband from
    every recent frame is, at once."""
    h = Harness(manual_source="rc", stick_deadband_us=100)
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    sent = [h.out.sticks]
    steps = [inp.SetpointRequest(HERE, 1.0), inp.SetpointRequest((2.0, 0.0, -1.5), 0.0)]
    for request in steps:
        cmds: tuple = (request,)
        for _ in range(100):
            echo = sent[max(0, len(sent) - 1 - lag)]
            h.pilot = inp.PilotInput(echo, (1800,), h.t)
            h.step(commands=cmds)
            cmds = ()
            sent.append(h.out.sticks)
            assert h.st.mode == "swing_free_loiter", (request, lag)
    jumps = [
        max(abs(a.yaw_us - b.yaw_us), abs(a.pitch_us - b.pitch_us))
        for a, b in zip(sent, sent[lag:], strict=False)
    ]
    assert max(jumps) > 100  # the echo was more than the deadband off the newest frame
    s = h.out.sticks
    h.pilot = inp.PilotInput(Sticks(s.roll_us + 150, s.pitch_us, s.yaw_us, s.throttle_us), (), h.t)
    out = h.step()
    assert out.mode == "manual" and h.mode_events()[-1][2] == "stick_override"
    assert out.sticks.roll_us == s.roll_us + 150


def test_rc_echo_window_follows_the_config():
    h = Harness(manual_source="rc", rc_echo_s=0.05)  # 1 + 5 frames at 100 Hz
    h.arm()
    h.step(10)
    assert len(h.st.sent_recent) == 6 and h.st.sent_recent[-1] == h.out.sticks
    h = Harness(manual_source="rc", rc_echo_s=0.0)  # only the last frame (the old rule)
    h.arm()
    h.step(10)
    assert h.st.sent_recent == (h.out.sticks,)


def test_lost_joystick_in_manual_is_failsafe_and_its_return_is_manual():
    h = Harness(manual_source="bus", initial_mode="manual", manual_timeout_s=0.2)
    h.sticks(throttle=1400)
    h.arm()
    h.step(5)
    h.step(21, pilot=False)
    assert h.out.mode == "failsafe" and h.mode_events()[-1][2] == "manual_stale"
    h.step(1)
    assert h.out.mode == "manual" and h.mode_events()[-1][2] == "manual_restored"


# ----------------------------------------------------------------- safety: link, limits


def test_link_back_resumes_in_position_hold_never_in_a_trajectory():
    h = Harness()
    h.arm()
    h.step(commands=[inp.TrajectoryRequest(CIRCLE), inp.ModeRequest("swing_free_trajectory")])
    h.step(100)
    h.step(30, link_ok=False)
    assert "link_down" in h.out.flags
    h.pos = (0.3, 0.1, -1.45)  # drifted while the link was down
    out = h.step()
    assert out.mode == "position_hold"
    assert h.mode_events()[-1] == ("swing_free_trajectory", "position_hold", "link_restored")
    assert h.st.setpoint == (0.3, 0.1, -1.45)


def test_rc_out_stays_in_range_whatever_comes_in():
    rng = random.Random(7)
    h = Harness(manual_source="bus")
    h.arm()
    for _ in range(2000):
        pos = tuple(rng.uniform(-50, 50) for _ in range(3)) if rng.random() < 0.3 else True
        cmds = []
        r = rng.random()
        if r < 0.02:
            cmds.append(inp.ModeRequest(rng.choice(MODES)))
        elif r < 0.04:
            cmds.append(inp.SetpointRequest(tuple(rng.uniform(-100, 100) for _ in range(3)), 3.0))
        elif r < 0.05:
            cmds.append(inp.TrajectoryRequest(CIRCLE))
        elif r < 0.06:
            cmds.append(inp.ArmRequest(rng.random() < 0.8))
        if rng.random() < 0.1:
            h.sticks(*(rng.randint(1000, 2000) for _ in range(4)))
        load = load_at(rng.uniform(-1, 1)) if rng.random() < 0.3 else None
        att = Attitude(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        out = h.step(pose=pos, commands=cmds, load=load, att=att, link_ok=rng.random() > 0.02)
        s = out.sticks
        assert all(1000 <= v <= 2000 for v in (s.roll_us, s.pitch_us, s.yaw_us))
        assert 1000 <= s.throttle_us <= 1900
        assert all(1000 <= v <= 2000 for v in out.aux.values())


# ----------------------------------------------------------------- malformed input


_LOAD = {
    "seq": 1,
    "t_capture_ns": 5,
    "pixel": None,
    "area_px": 0,
    "swing_rad": None,
    "latency_ms": 1,
}


@pytest.mark.parametrize(
    "topic, msg, reason",
    [
        # the schema's checks (types, shapes, required fields, NaN): counted by the bus
        ("vehicle/pose", {"pos_ned_m": [0, 0], "yaw_rad": 0}, "bad_type"),
        ("vehicle/pose", {"pos_ned_m": [0, float("nan"), 0], "yaw_rad": 0}, "not_finite"),
        ("vehicle/pose", {"pos_ned_m": [0, 0, 0], "yaw_rad": "north"}, "bad_type"),
        ("vehicle/pose", {"pos_ned_m": [0, 0, 0], "yaw_rad": 0, "vel_ned_m_s": [1]}, "bad_type"),
        ("load", {**_LOAD, "valid": "yes", "load_ned_m": None}, "bad_type"),
        ("load", {"seq": 1, "valid": True, "load_ned_m": None}, "missing_field"),
        ("control/manual", {"rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500}}, "missing_field"),
        ("control/arm", {"arm": "yes"}, "bad_type"),
        ("control/setpoint", {"pos_ned_m": [1, 2, None]}, "bad_type"),
        (
            "control/trajectory",
            {
                "kind": "spiral",
                "center_ned_m": [0, 0, -1],
                "size_m": 1,
                "period_s": 5,
                "swing_free": True,
            },
            "bad_type",
        ),
        ("control/mode", {"mode": "failsafe"}, "unknown_mode"),
        # the controller's own checks (ranges, meaning): counted by the controller
        ("vehicle/pose", {"pos_ned_m": [0, 0, 1e9], "yaw_rad": 0}, "bad_pose"),
        ("load", {**_LOAD, "valid": True, "load_ned_m": None}, "bad_load"),
        ("load", {**_LOAD, "valid": True, "load_ned_m": [0, 0, -1]}, "bad_load"),
        (
            "control/manual",
            {"rc_us": {"roll": 3000, "pitch": 1500, "yaw": 1500, "throttle": 1000}},
            "bad_manual",
        ),
        (
            "control/trajectory",
            {
                "kind": "hover",
                "center_ned_m": [0, 0, -1],
                "size_m": 1,
                "period_s": 5,
                "swing_free": True,
            },
            "bad_trajectory",
        ),
        (
            "control/trajectory",
            {
                "kind": "circle",
                "center_ned_m": [0, 0, -1],
                "size_m": 1,
                "period_s": 0,
                "swing_free": True,
            },
            "bad_trajectory",
        ),
    ],
)
def test_malformed_messages_are_rejected_with_a_reason(topic, msg, reason):
    parsers = {
        **inp.COMMAND_PARSERS,
        "vehicle/pose": lambda m: inp.parse_pose(m, 0),
        "load": lambda m: inp.parse_load(m, 0),
        "control/manual": lambda m: inp.parse_manual(m, 0),
    }
    with pytest.raises((inp.InputError, topics.MessageError)) as e:
        parsers[topic](topics.message(topic, msg))
    assert e.value.reason == reason


def test_follows_an_fc_that_disarmed_by_itself():
    h = Harness()
    h.arm()

    def fc_says(st, armed, dt_ns):
        return controller_step(st, Inputs(fc_armed=armed), h.cfg, h.t + dt_ns)

    # not yet seen armed (the FC may still be checking its arming conditions): kept
    st, out = fc_says(h.st, False, 1)
    assert st.armed and not out.events
    seen, _ = fc_says(h.st, True, 2)
    assert seen.fc_seen_armed
    gone, out = fc_says(seen, False, 3)
    assert not gone.armed and out.aux == {5: 1000}
    assert [(e.kind, e.new, e.cause) for e in out.events] == [("arm", "false", "fc_disarmed")]


def test_gives_up_an_arm_the_fc_refuses():
    h = Harness(arm_confirm_s=1.0)
    h.arm()
    st, out = h.st, None
    for i in range(1, 120):  # the FC keeps saying disarmed (throttle, angle, ...)
        t = h.t + i * 10_000_000
        pose = inp.PoseSample(HERE, None, 0.0, t)
        st, out = controller_step(st, Inputs(pose=pose, fc_armed=False), h.cfg, t)
        if out.events:
            break
    assert not st.armed and i > 99
    assert [(e.new, e.cause) for e in out.events] == [("false", "fc_refused_arm")]


def test_until_the_fc_arms_throttle_idles_and_the_arm_switch_is_retoggled():
    """A flight controller arms only with throttle low, and latches a refused arm until its
    switch is toggled: until it reports armed, loadcam sends idle throttle and drops the arm
    switch for ARM_TOGGLE_S every ARM_RETRY_S; once armed, position hold flies."""
    from loadcam.control.step import ARM_RETRY_S, ARM_TOGGLE_S

    h = Harness(arm_confirm_s=3.0)
    h.arm()
    t_arm = h.t
    throttle, switch = [], []
    for i in range(1, 200):  # 2 s of an FC still saying "disarmed"
        t = t_arm + i * 10_000_000
        pose = inp.PoseSample(HERE, (0.0, 0.0, 0.0), 0.0, t)
        h.st, out = controller_step(h.st, Inputs(pose=pose, fc_armed=False), h.cfg, t)
        throttle.append(out.sticks.throttle_us)
        switch.append(((t - t_arm) / 1e9, out.aux[5]))
        assert "arming" in out.flags and h.st.armed
    assert set(throttle) == {1000}
    low = [t for t, us in switch if us == 1000]
    assert low, "the arm switch was never toggled"
    assert min(low) >= ARM_RETRY_S - ARM_TOGGLE_S - 0.011 and max(low) < 2 * ARM_RETRY_S
    assert any(us == 1800 and t > min(low) + ARM_TOGGLE_S for t, us in switch)  # high again
    # the FC arms: the switch stays high and throttle leaves idle to hold position
    for i in range(200, 400):
        t = t_arm + i * 10_000_000
        pose = inp.PoseSample(HERE, (0.0, 0.0, 0.0), 0.0, t)
        h.st, out = controller_step(h.st, Inputs(pose=pose, fc_armed=True), h.cfg, t)
        assert out.aux[5] == 1800 and "arming" not in out.flags
    assert out.sticks.throttle_us > 1200


def test_pose_without_velocity_at_half_the_loop_rate_still_flies_well():
    """A mocap bridge sending positions only, at 50 Hz to a 100 Hz loop, with arrival
    jitter: the velocity comes from the sender's stamps, and a 1 m step settles."""
    from loadcam.control.model import ModelParams, ModelState, model_step

    rng = random.Random(3)
    cfg = StepConfig.from_config(from_dict(Config, {"control": {"manual_source": "bus"}}))
    st = initial_state(cfg)
    s = ModelState(pos=HERE)
    mp = ModelParams(mass_ratio=0.0)
    t = 10_000_000_000
    pose = None
    north = []
    for i in range(1500):
        t += 10_000_000
        if i % 2 == 0:  # sent 8 ms ago on the sender's exact schedule, arrived 0-8 ms later
            sent = t - 8_000_000
            pose = inp.PoseSample(s.pos, None, 0.0, sent + rng.randint(0, 8_000_000), sent)
        cmds = ()
        if i == 0:
            cmds = (inp.ArmRequest(True),)
        elif i == 1:
            cmds = (inp.SetpointRequest((1.0, 0.0, -1.5), None),)
        st, out = controller_step(
            st, Inputs(pose, None, Attitude(s.roll, s.pitch, 0.0), None, cmds), cfg, t
        )
        s = model_step(s, out.command, mp, 0.01)
        north.append(s.pos[0])
        if i == 300:
            assert st.pose.vel is not None and st.pose.vel[0] == pytest.approx(s.vel[0], abs=0.05)
    assert max(north) < 1.1
    assert all(abs(x - 1.0) < 0.05 for x in north[600:])


def test_link_back_never_resumes_a_trajectory_even_disarmed():
    h = Harness()
    h.step(commands=[inp.TrajectoryRequest(CIRCLE), inp.ModeRequest("swing_free_trajectory")])
    assert h.st.mode == "swing_free_trajectory" and not h.st.armed
    h.step(10, link_ok=False)
    h.step()
    assert h.st.mode == "position_hold"
    # and at start-up (no link yet, disarmed, holding) a first link is no event at all
    g = Harness()
    g.step(3, link_ok=False)
    g.step(3)
    assert g.events == []


@pytest.mark.parametrize(
    "true_hover_us, overshoot_m", [(1330.0, 0.5), (1360.0, 0.1), (1400.0, 0.1)]
)
def test_take_off_ramps_the_height_and_learns_the_hover_throttle(true_hover_us, overshoot_m):
    """From the ground to 1.8 m: the height reference climbs at max_climb_m_s and slows as
    it arrives, the height integrator waits while the throttle spools up and the reference
    moves, then learns a configured hover throttle that is 8 % high or 11 % low."""
    from loadcam.control.model import ModelParams, ModelState, model_step

    cfg = StepConfig.from_config(from_dict(Config, {"control": {"manual_source": "bus"}}))
    st = initial_state(cfg)
    s = ModelState(pos=(0.0, 0.0, -0.15))
    mp = ModelParams(mass_ratio=0.0, hover_throttle_us=true_hover_us)
    t = 10_000_000_000
    up = []
    for i in range(2500):
        t += 10_000_000
        cmds = ()
        if i == 0:
            cmds = (inp.ArmRequest(True), inp.SetpointRequest((0.0, 0.0, -1.8), None))
        pose = inp.PoseSample(s.pos, s.vel, 0.0, t)
        st, out = controller_step(
            st, Inputs(pose, None, Attitude(s.roll, s.pitch, 0.0), None, cmds), cfg, t
        )
        if i == 100:  # 1 s in: the reference is 1 m/s up the ramp, not at 1.8 m
            assert out.setpoint[2] == pytest.approx(-0.15 - 1.0, abs=0.02)
        s = model_step(s, out.command, mp, 0.01)
        if s.pos[2] > -0.15:  # the ground holds it up
            s = replace(s, pos=(s.pos[0], s.pos[1], -0.15), vel=(s.vel[0], s.vel[1], 0.0))
        up.append(-s.pos[2])
    assert max(up) < 1.8 + overshoot_m
    assert all(abs(h - 1.8) < 0.05 for h in up[-500:])


def test_vertical_ramp():
    from loadcam.control.trajectory import vertical_ramp

    assert vertical_ramp(0.0, -1.0, 1.0, 0.5, 0.01) == (pytest.approx(-0.01), pytest.approx(-1.0))
    assert vertical_ramp(0.0, 1.0, 1.0, 0.5, 0.01) == (pytest.approx(0.005), pytest.approx(0.5))
    # near the goal it slows: v = sqrt(2 a d) = sqrt(2 * 1 * 0.08) = 0.4 m/s
    assert vertical_ramp(0.0, -0.08, 1.0, 0.5, 0.01)[1] == pytest.approx(-0.4)
    assert vertical_ramp(0.0, -0.00005, 1.0, 0.5, 0.01) == (-0.00005, None)
    assert vertical_ramp(0.0, -5.0, 0.0, 0.0, 0.01) == (-5.0, None)  # unlimited


def _fly_accelerating(h, accel_e, att, seconds, load=None):
    """Steps with a pose that accelerates east at ``accel_e`` while the FC reports ``att``
    (the motion carries on from the last call)."""
    vel, east = getattr(h, "vel_e", 0.0), getattr(h, "east", HERE[1])
    for _ in range(round(seconds * 100)):
        h.t += 10_000_000
        vel += accel_e * 0.01
        east += vel * 0.01
        h.vel_e, h.east = vel, east
        p = inp.PoseSample((HERE[0], east, HERE[2]), (0.0, vel, 0.0), 0.0, h.t)
        ld = load(h.t) if callable(load) else load
        h.st, h.out = controller_step(h.st, Inputs(p, ld, att, None, (), True), h.cfg, h.t)
    return h.out


def test_an_fc_attitude_that_does_not_explain_the_motion_is_flagged_and_holds_the_swing_off():
    """The FC says level while the vehicle accelerates 2 m/s² east (its horizon 12° off):
    after attitude_mismatch_s the flag is up and the swing term is off; a tilt that does
    explain the acceleration is never flagged."""
    h = Harness()
    h.arm()
    h.step(commands=[inp.ModeRequest("swing_free_loiter")])
    out = _fly_accelerating(h, 0.0, Attitude(), 2.0, load=load_at(0.05))
    assert "attitude_mismatch" not in out.flags and "swing_off" not in out.flags
    out = _fly_accelerating(h, 2.0, Attitude(), 0.9, load=load_at(0.05))
    assert "attitude_mismatch" not in out.flags  # not yet: it must last 1 s
    out = _fly_accelerating(h, 2.0, Attitude(), 1.0, load=load_at(0.05))
    assert {"attitude_mismatch", "swing_off"} <= set(out.flags)
    assert h.st.damp.engage == 0.0  # the accel law's term faded out
    h2 = Harness()
    h2.arm()
    mu = h2.cfg.swing.mass_ratio
    roll = math.atan(2.0 / ((1 + mu) * 9.80665))  # right wing down: accelerates east
    out = _fly_accelerating(h2, 2.0, Attitude(roll=roll), 3.0)
    assert "attitude_mismatch" not in out.flags
    h3 = Harness(attitude_mismatch_m_s2=0.0)  # off
    h3.arm()
    out = _fly_accelerating(h3, 2.0, Attitude(), 3.0)
    assert "attitude_mismatch" not in out.flags
