"""The controller's loop body as one pure function:
``controller_step(state, inputs, cfg, now_ns) -> (state, outputs)``.

It takes the newest inputs the process has (pose, load, attitude, pilot sticks, the
commands that arrived since the last step, whether the FC link is up), decides the mode
(table 7.5, :mod:`loadcam.control.modes`), runs the one position controller with or
without the swing term and a trajectory, and returns the RC channels to send plus what to
publish and log. No I/O and no clock: ``now_ns`` is CLOCK_MONOTONIC passed in.

Safety (each a designed state, never an exception): a pose older than ``pose_timeout_s``
or jumping more than ``pose_jump_m`` (not followed) → failsafe in automatic modes; no
valid load for ``load_timeout_s`` while load messages keep coming (a detection gap) → the
filter bridges up to ``swing_bridge_s``, then the swing term is off (position hold goes
on), flagged; no load message at all for ``load_stream_timeout_s`` (3 frame periods: the
tracker is gone) → the swing term is off at once, flagged ``load_stream_stale``; pilot
sticks beyond the deadband in an automatic mode (read back with MSP_RC: beyond it from every
frame sent within ``rc_echo_s``, since the FC echoes our own frames late) → manual; a
ground joystick lost in manual → failsafe; the FC link back → position hold at where the
vehicle is (never straight back into a trajectory); arming only on ``control/arm``, and
given up when the FC disarms by itself or never arms.

Height changes ramp at the climb/descent limits, and the height integrator waits while
they do, so it learns the hover throttle instead of winding up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from loadcam.config import Config, ControlConfig
from loadcam.control import laws, pendulum, safety, swing
from loadcam.control.inputs import (
    ArmRequest,
    Command,
    LoadSample,
    ModeRequest,
    PilotInput,
    PoseSample,
    SetpointRequest,
    TrajectoryRequest,
)
from loadcam.control.laws import AttitudeCommand, ControlParams, Measured, Sticks, Target, Vec3
from loadcam.control.modes import MODE_TABLE, switch_band
from loadcam.control.swing import SwingParams
from loadcam.control.trajectory import TrajectorySpec, vertical_ramp, with_lead_in
from loadcam.estimate import fallback
from loadcam.types import Attitude

HOLD_MODES = ("position_hold", "swing_free_loiter")
RAMP_ACCEL_M_S2 = 1.0  # how hard the height reference starts and stops a climb or descent
# Until the FC reports armed, loadcam holds throttle at its minimum (a flight controller
# arms only with throttle low) and re-toggles the arm switch every ARM_RETRY_S, holding it
# low for ARM_TOGGLE_S: Betaflight latches a refused arm (ARMSWITCH) until the switch is
# toggled, so a single refusal (a frame late at the arm moment: RXLOSS) would otherwise be
# final. The period spans two MSP_STATUS reads, so the FC's "armed" is normally seen first.
ARM_RETRY_S = 1.0
ARM_TOGGLE_S = 0.15
ADAPT_STEP = 1.01  # adapt_cable: the gains follow the identified length on this ratio grid
JERK_H_S = 0.01  # the path's jerk (for the equilibrium swing rate) by this difference


def _shaped_target(
    spec: TrajectorySpec,
    start: Vec3,
    lead_in_s: float,
    t: float,
    shaper: tuple[tuple[float, float], ...],
) -> Target:
    """The trajectory (with its lead-in) convolved with the input shaper's impulses:
    position, velocity and acceleration are the weighted sums of delayed copies."""
    if len(shaper) == 1:
        return with_lead_in(spec, start, lead_in_s, t)
    pos = [0.0, 0.0, 0.0]
    vel = [0.0, 0.0, 0.0]
    acc = [0.0, 0.0, 0.0]
    yaw = spec.yaw
    for ti, wi in shaper:
        tgt = with_lead_in(spec, start, lead_in_s, max(t - ti, 0.0))
        for i in range(3):
            pos[i] += wi * tgt.pos[i]
            vel[i] += wi * (tgt.vel[i] if t >= ti else 0.0)
            acc[i] += wi * (tgt.acc[i] if t >= ti else 0.0)
        yaw = tgt.yaw
    return Target((pos[0], pos[1], pos[2]), yaw, (vel[0], vel[1], vel[2]), (acc[0], acc[1], acc[2]))


@dataclass(frozen=True)
class StepConfig:
    control: ControlConfig
    laws: ControlParams
    swing: swing.SwingParams
    estimate: fallback.EstimateParams | None = None  # camera-free fallback; None = off
    config: Config | None = None  # to rebuild the swing parameters for another length
    ident: pendulum.IdParams = field(default_factory=pendulum.IdParams)
    _by_length: dict[int, SwingParams] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_config(cls, cfg: Config) -> StepConfig:
        return cls(
            cfg.control,
            ControlParams.from_config(cfg.control),
            swing.SwingParams.from_config(cfg),
            fallback.EstimateParams.from_config(cfg),
            cfg,
        )

    def swing_for(self, length_m: float) -> SwingParams:
        """The swing parameters for a cable of ``length_m`` (``control.adapt_cable``),
        on a 1 % grid of lengths, built once each."""
        if self.config is None:
            return self.swing
        k = round(math.log(length_m) / math.log(ADAPT_STEP))
        got = self._by_length.get(k)
        if got is None:
            got = swing.SwingParams.from_config(self.config, ADAPT_STEP**k)
            self._by_length[k] = got
        return got


@dataclass(frozen=True)
class Inputs:
    pose: PoseSample | None = None  # the newest pose received (repeats are ignored)
    load: LoadSample | None = None  # the newest load message received
    attitude: Attitude | None = None  # from MSP_ATTITUDE, loadcam convention
    pilot: PilotInput | None = None  # MSP_RC read-back or control/manual
    commands: tuple[Command, ...] = ()  # arrived since the last step, in order
    link_ok: bool = True
    fc_armed: bool | None = None  # the FC's own arm state (MSP_STATUS), when known


@dataclass(frozen=True)
class Event:
    t_ns: int
    kind: str  # "mode" | "arm"
    old: str
    new: str
    cause: str
    detail: str = ""


@dataclass(frozen=True)
class ControllerState:
    mode: str = "position_hold"
    armed: bool = False
    setpoint: Vec3 | None = None
    yaw_sp: float = 0.0
    trajectory: TrajectorySpec | None = None
    traj_t0_ns: int = 0
    traj_start: Vec3 = (0.0, 0.0, 0.0)
    target: Target | None = None  # the last target, without the swing offset
    pid: laws.ControlState = field(default_factory=laws.ControlState)
    swing_filter: swing.SwingFilter = field(default_factory=swing.SwingFilter)
    offset: swing.OffsetState = field(default_factory=swing.OffsetState)
    damp: swing.DampState = field(default_factory=swing.DampState)  # swing_law accel
    ident: pendulum.PendulumId = field(default_factory=pendulum.PendulumId)
    # a setpoint step being shaped (swing_shaper): (from, to, t0_ns); applies while the
    # setpoint is still ``to``
    shaping: tuple[Vec3, Vec3, int] | None = None
    pose: PoseSample | None = None  # the last accepted pose
    pose_seen_ns: int = -1
    load_seen: tuple[int, int] | None = None  # (seq, rx_ns) of the last load message
    load_valid_ns: int | None = None  # rx time of the last valid load
    load_angles: tuple[float, float] | None = None  # raw, for swing_estimator: none
    failsafe_since_ns: int = 0
    failsafe_cause: str = ""
    last_cmd: AttitudeCommand | None = None
    sent: Sticks | None = None
    sent_recent: tuple[Sticks, ...] = ()  # the frames sent within rc_echo_s, newest last
    switch_band: int | None = None
    last_now_ns: int | None = None
    link_down: bool = False
    fc_seen_armed: bool = False  # the FC reported armed since our last arm command
    armed_ns: int = 0  # when the last arm command was taken
    ref_d: float | None = None  # the ramped height reference (NED d)
    estimator: fallback.EstimatorState = field(default_factory=fallback.EstimatorState)
    att_check: safety.AttitudeCheck = field(default_factory=safety.AttitudeCheck)


@dataclass(frozen=True)
class Outputs:
    sticks: Sticks
    aux: dict[int, int]  # RC channel number (1-based, >= 5) -> µs
    mode: str
    armed: bool
    setpoint: Vec3 | None  # the effective setpoint (with the swing offset)
    target: Target | None
    swing: swing.SwingEstimate | None
    swing_offset: tuple[float, float]
    flags: tuple[str, ...]
    events: tuple[Event, ...]
    rejects: tuple[str, ...]  # counter names of inputs refused this step
    command: AttitudeCommand
    swing_source: str = "none"  # vision | model | none (loadcam.estimate.fallback)
    swing_choice: fallback.Choice | None = None
    pendulum: pendulum.PendulumEstimate | None = None  # identified in flight
    cable_length_m: float = 0.0  # the length the swing gains use (adapt_cable)


def _with(st: ControllerState, **changes: Any) -> ControllerState:
    """``dataclasses.replace`` for the controller state without its per-field overhead
    (ControllerState has no ``__post_init__``); the loop makes ~15 of these a step."""
    new = object.__new__(ControllerState)
    fields = dict(st.__dict__)
    if not changes.keys() <= fields.keys():
        raise TypeError(f"ControllerState has no field(s) {sorted(changes.keys() - fields.keys())}")
    fields.update(changes)
    object.__setattr__(new, "__dict__", fields)
    return new


def initial_state(cfg: StepConfig) -> ControllerState:
    return ControllerState(mode=cfg.control.initial_mode)


def _measured(st: ControllerState, att: Attitude | None) -> Measured:
    pose = st.pose
    pos = pose.pos if pose else (0.0, 0.0, 0.0)
    yaw = pose.yaw if pose else (att.yaw if att else 0.0)
    roll, pitch = (att.roll, att.pitch) if att else (0.0, 0.0)
    return Measured(pos, pose.vel if pose else None, roll, pitch, yaw)


class _Step:
    """The working data of one step (a namespace, not an object with a life of its own)."""

    def __init__(self, st: ControllerState, cfg: StepConfig, now_ns: int) -> None:
        self.st = st
        self.cfg = cfg
        self.now = now_ns
        self.events: list[Event] = []
        self.rejects: list[str] = []
        self.flags: set[str] = set()

    # -- mode changes
    def enter(
        self, new: str, cause: str, m: Measured, detail: str = "", fresh: bool = False
    ) -> None:
        """Switch to ``new`` bumplessly; ``fresh`` restarts a hold mode where the vehicle is
        even when coming from another automatic mode."""
        st, old = self.st, self.st.mode
        if new == old and not fresh:
            return
        from_auto_hold = old in (*HOLD_MODES, "swing_free_trajectory") and not fresh
        if new in HOLD_MODES:
            if fresh:
                st = self._fresh_hold(st, m)
            elif old == "swing_free_trajectory" and st.target is not None:
                st = _with(st, setpoint=st.target.pos, yaw_sp=st.target.yaw)
            elif not from_auto_hold:
                st = self._fresh_hold(st, m)
        elif new == "swing_free_trajectory":
            if not from_auto_hold:
                st = self._fresh_hold(st, m)
            start = st.target.pos if st.target is not None and from_auto_hold else m.pos
            st = _with(st, traj_t0_ns=self.now, traj_start=start)
        elif new == "failsafe":
            st = _with(st, failsafe_since_ns=self.now, failsafe_cause=cause)
        self.st = _with(st, mode=new)
        self.events.append(Event(self.now, "mode", old, new, cause, detail))

    def _fresh_hold(self, st: ControllerState, m: Measured) -> ControllerState:
        """Bumpless entry at zero error: hold where the vehicle is, integrators reset. The
        learned hover throttle comes from the pilot's throttle when the pilot was flying,
        is kept from before a failsafe, and starts at the configured one at arming."""
        lp = self.cfg.laws
        if st.last_cmd is None:  # nothing sent yet: slew from idle, level
            st = _with(st, last_cmd=AttitudeCommand(0.0, 0.0, 0.0, lp.min_throttle_us))
        if not st.armed:
            pid = laws.bumpless_state(st.last_cmd, m, lp, hover_from_previous=False)
        elif st.mode == "failsafe":
            pid = laws.bumpless_state(st.last_cmd, m, lp, z_integral=st.pid.axes[2].integral)
        else:
            pid = laws.bumpless_state(st.last_cmd, m, lp)
        return _with(
            st, setpoint=m.pos, yaw_sp=m.yaw, target=Target(m.pos, m.yaw), pid=pid, ref_d=None
        )

    def request(self, mode: str, cause: str, m: Measured, pose_ok: bool, pilot_ok: bool) -> None:
        spec = MODE_TABLE[mode]
        if spec.needs_pose and not pose_ok:
            self.rejects.append("mode_needs_pose")
        elif spec.follows_trajectory and self.st.trajectory is None:
            self.rejects.append("mode_needs_trajectory")
        elif mode == "manual" and not pilot_ok:
            self.rejects.append("mode_needs_pilot")
        else:
            self.enter(mode, cause, m)


def controller_step(
    st: ControllerState, inp: Inputs, cfg: StepConfig, now_ns: int
) -> tuple[ControllerState, Outputs]:
    c, lp, sp = cfg.control, cfg.laws, cfg.swing
    dt = 1.0 / c.rate_hz if st.last_now_ns is None else (now_ns - st.last_now_ns) / 1e9
    dt = min(max(dt, 1e-4), 0.1)
    w = _Step(st, cfg, now_ns)

    # -- pose: accept, or reject a jump (not followed; it ages into "stale")
    if inp.pose is not None and inp.pose.rx_ns != w.st.pose_seen_ns:
        w.st = _with(w.st, pose_seen_ns=inp.pose.rx_ns)
        # checked in flight in the automatic modes; on the ground (the vehicle carried to
        # another spot) and in manual the pose source is trusted and becomes the reference
        checked = w.st.armed and w.st.mode != "manual"
        jump = safety.pose_jump(w.st.pose, inp.pose, c.pose_jump_m) if checked else None
        if jump is None:
            w.st = _with(w.st, pose=_with_velocity(inp.pose, w.st.pose))
            t_pose = inp.pose.t_ns if inp.pose.t_ns is not None else inp.pose.rx_ns
            w.st = _with(
                w.st,
                ident=pendulum.push_pose(w.st.ident, t_pose, *inp.pose.pos),
            )
        else:
            w.rejects.append("pose_jump")
    pose = w.st.pose
    pose_ok = pose is not None and (now_ns - pose.rx_ns) / 1e9 <= c.pose_timeout_s
    if not pose_ok:
        w.flags.add("pose_stale")
    if inp.attitude is None:
        w.flags.add("no_attitude")
    m = _measured(w.st, inp.attitude)

    # -- the pendulum identified in flight (up to the last step): a warning when the
    #    config's cable is off, and with adapt_cable the swing gains and filter follow it
    ident = pendulum.estimate(w.st.ident, cfg.ident)
    if ident is not None and ident.ready:
        if abs(ident.length_m / cfg.swing.cable_length_m - 1.0) > c.cable_warn_fraction:
            w.flags.add("cable_mismatch")
        if c.adapt_cable:
            sp = cfg.swing_for(ident.length_m)
            w.flags.add("cable_adapted")
    # -- load → pendulum filter (at capture time) → swing estimate now
    w.st = _take_load(w, inp.load, now_ns, sp)
    # A stale *stream* (no load message at all, valid or not, for 3 frame periods: the
    # tracker is gone) is not a detection gap: the swing term goes at once, never bridged,
    # and the filter restarts with the first detection of a tracker that comes back.
    seen = w.st.load_seen
    stream_ok = seen is not None and (now_ns - seen[1]) / 1e9 <= sp.stream_timeout_s
    if not stream_ok:
        w.flags.add("load_stream_stale")
        if w.st.swing_filter.n is not None or w.st.swing_filter.inputs:
            w.st = _with(w.st, swing_filter=swing.SwingFilter())
    flt = w.st.swing_filter
    if not stream_ok:
        est = None
    elif sp.estimator == "kalman":
        if flt.n is not None and (now_ns - flt.t_ns) / 1e9 <= sp.load_timeout_s + sp.bridge_s + 1.0:
            a_n, a_e = laws.accel_from_tilt(m.roll, m.pitch, m.yaw)
            flt = swing.push_accel(flt, now_ns, a_n, a_e)
        elif flt.inputs:
            flt = replace(flt, inputs=())
        w.st = _with(w.st, swing_filter=flt)
        est = swing.estimate(flt, now_ns, sp)
    else:
        age = math.inf if w.st.load_valid_ns is None else (now_ns - w.st.load_valid_ns) / 1e9
        est = swing.raw_estimate(w.st.load_angles, age, sp)
    valid_age = math.inf if w.st.load_valid_ns is None else (now_ns - w.st.load_valid_ns) / 1e9
    if valid_age > sp.load_timeout_s:
        w.flags.add("load_stale")
    if est is not None and est.bridged:
        w.flags.add("swing_bridged")
    est, choice = _swing_source(w, est, inp, m, dt)
    mismatch = _attitude_check(w, m, est, pose_ok, inp.attitude is not None, dt)

    # -- pilot input
    pilot = inp.pilot
    pilot_ok = pilot is not None and (now_ns - pilot.rx_ns) / 1e9 <= c.manual_timeout_s
    if not pilot_ok:
        w.flags.add("pilot_stale")

    # -- commands from the ground, in order
    for request in inp.commands:
        if isinstance(request, ModeRequest):
            w.request(request.mode, "bus", m, pose_ok, pilot_ok)
        elif isinstance(request, SetpointRequest):
            shaping = None
            if sp.shaper != "none" and w.st.setpoint is not None and w.st.target is not None:
                # shaped from where the reference is now (a step may interrupt another)
                shaping = (w.st.target.pos, request.pos, now_ns)
            w.st = _with(
                w.st,
                setpoint=request.pos,
                yaw_sp=w.st.yaw_sp if request.yaw is None else request.yaw,
                shaping=shaping,
            )
        elif isinstance(request, TrajectoryRequest):
            w.st = _with(w.st, trajectory=request.spec)
            if w.st.mode == "swing_free_trajectory":  # restart the new one from here
                start = w.st.target.pos if w.st.target else m.pos
                w.st = _with(w.st, traj_t0_ns=now_ns, traj_start=start)
        elif isinstance(request, ArmRequest):
            _arm(w, request.arm, m, pose_ok, pilot_ok)

    # -- the RC mode switch (acts when it moves to another position)
    if c.mode_channel and pilot_ok and pilot is not None:
        value = pilot.channel(c.mode_channel)
        if value is not None:
            band = switch_band(value, len(c.mode_channel_modes))
            if band != w.st.switch_band:
                w.st = _with(w.st, switch_band=band)
                w.request(c.mode_channel_modes[band], "rc_switch", m, pose_ok, pilot_ok)

    # -- pilot stick override of an automatic mode (in flight)
    spec = MODE_TABLE[w.st.mode]
    if spec.automatic and w.st.armed and pilot_ok and pilot is not None:
        # MSP_RC read-back: compared with every frame sent within rc_echo_s (a late echo
        # of our own output is not the pilot); a ground joystick: with centre
        reference = w.st.sent_recent if c.manual_source == "rc" else None
        if safety.stick_override(pilot, reference, c.stick_deadband_us):
            w.enter("manual", "stick_override", m)

    # -- the FC disarmed on its own (its failsafe, crash detection, the pilot's switch):
    #    follow it, so that flying again needs a new, explicit arm command
    #    (or it never armed within arm_confirm_s: its arming checks refused)
    if w.st.armed and inp.fc_armed is not None:
        if inp.fc_armed:
            if not w.st.fc_seen_armed:
                w.st = _with(w.st, fc_seen_armed=True)
        elif w.st.fc_seen_armed:
            w.st = _with(w.st, armed=False, fc_seen_armed=False)
            w.events.append(Event(now_ns, "arm", "true", "false", "fc_disarmed"))
        elif (now_ns - w.st.armed_ns) / 1e9 > c.arm_confirm_s:
            w.st = _with(w.st, armed=False)
            w.events.append(Event(now_ns, "arm", "true", "false", "fc_refused_arm"))

    # -- the FC link came back: resume in position hold where the vehicle is
    if not inp.link_ok:
        w.flags.add("link_down")
        w.st = _with(w.st, link_down=True)
    elif w.st.link_down:
        w.st = _with(w.st, link_down=False)
        spec = MODE_TABLE[w.st.mode]
        # a trajectory is never resumed; a hold in flight restarts where the vehicle is
        if spec.follows_trajectory or (w.st.armed and spec.holds_position and pose_ok):
            w.enter("position_hold", "link_restored", m, fresh=True)

    # -- armed by loadcam but not (yet) by the FC: idle throttle, arm switch re-toggled
    arming = w.st.armed and inp.fc_armed is False and not w.st.fc_seen_armed
    if arming:
        w.flags.add("arming")

    # -- failsafe entry and exit (only while armed: on the ground nothing flies)
    if w.st.armed:
        if MODE_TABLE[w.st.mode].needs_pose and not pose_ok:
            w.enter("failsafe", "pose_stale", m)
        elif w.st.mode == "manual" and not pilot_ok:
            w.enter("failsafe", "manual_stale", m)
        elif w.st.mode == "failsafe":
            if w.st.failsafe_cause == "pose_stale" and pose_ok:
                w.enter("position_hold", "pose_restored", m)
            elif w.st.failsafe_cause == "manual_stale" and pilot_ok:
                w.enter("manual", "manual_restored", m)

    # -- the command for this mode
    st2 = w.st
    spec = MODE_TABLE[st2.mode]
    offset = st2.offset
    target: Target | None = st2.target
    if not st2.armed or arming:
        cmd = AttitudeCommand(0.0, 0.0, 0.0, lp.min_throttle_us)
        st2 = _with(
            st2,
            pid=laws.bumpless_state(cmd, m, lp, hover_from_previous=False),
            offset=swing.OffsetState(),
            damp=swing.DampState(),
        )
    elif st2.mode == "manual" and pilot is not None:
        cmd = laws.from_sticks(pilot.sticks, lp)
    elif st2.mode == "manual" or st2.mode == "failsafe":
        hover = _learned_hover_us(st2, lp)
        fs = safety.failsafe_command(
            (now_ns - st2.failsafe_since_ns) / 1e9, hover, c.failsafe_hold_s, c.failsafe_descent_us
        )
        cmd = _slewed(fs, st2.last_cmd, lp, dt)
    else:
        eq = swing.HOLD
        if spec.follows_trajectory and st2.trajectory is not None:
            t = (now_ns - st2.traj_t0_ns) / 1e9
            damp = st2.trajectory.swing_free
            traj, start = st2.trajectory, st2.traj_start
            shaper = swing.shaper_of(sp) if damp else ((0.0, 1.0),)
            target = _shaped_target(traj, start, c.traj_lead_in_s, t, shaper)
            if damp and sp.reference == "equilibrium":
                ahead = _shaped_target(traj, start, c.traj_lead_in_s, t + JERK_H_S, shaper)
                jerk = tuple((ahead.acc[i] - target.acc[i]) / JERK_H_S for i in range(3))
                eq = swing.equilibrium(target.acc, (jerk[0], jerk[1], jerk[2]))
        else:
            setpoint = st2.setpoint if st2.setpoint is not None else m.pos
            damp = spec.swing_damping
            shp = st2.shaping
            if damp and shp is not None and shp[1] == setpoint:
                frac = swing.shaped_fraction(swing.shaper_of(sp), (now_ns - shp[2]) / 1e9)
                a, b = shp[0], shp[1]
                setpoint = (a[0] + frac * (b[0] - a[0]), a[1] + frac * (b[1] - a[1]), b[2])
            target = Target(setpoint, st2.yaw_sp)
        # height changes (a take-off, a new setpoint) ramp at the climb/descent limits, so
        # the height integrator learns the hover throttle instead of winding up
        ref_d = m.pos[2] if st2.ref_d is None else st2.ref_d
        target_d = target.pos[2]
        ref_d, vel_d = vertical_ramp(
            ref_d, target.pos[2], c.max_climb_m_s, c.max_descent_m_s, dt, RAMP_ACCEL_M_S2
        )
        if vel_d is not None or ref_d != target.pos[2]:
            target = replace(
                target,
                pos=(target.pos[0], target.pos[1], ref_d),
                vel=(target.vel[0], target.vel[1], 0.0 if vel_d is None else vel_d),
                acc=(target.acc[0], target.acc[1], 0.0),
            )
        st2 = _with(st2, ref_d=ref_d)
        if damp and mismatch:  # the filter's input is the FC's attitude: not to be trusted
            damp = False
            w.flags.add("swing_off")
        if damp and est is None:
            w.flags.add("swing_off")
        if sp.law == "accel":
            est_c = est
            if est is not None and choice.source == "vision" and sp.estimator == "kalman":
                # lead_s further through the filter (a camera-free estimate is used as is)
                est_c = swing.predict(st2.swing_filter, now_ns, sp) or est
            damp_st, (a_sn, a_se) = swing.accel_step(st2.damp, est_c if damp else None, sp, dt, eq)
            st2 = _with(st2, damp=damp_st)
            shifted = replace(
                target, acc=(target.acc[0] + a_sn, target.acc[1] + a_se, target.acc[2])
            )
        else:
            if eq is not swing.HOLD and est is not None:
                est = replace(
                    est,
                    angle_n=est.angle_n - eq.angle_n,
                    angle_e=est.angle_e - eq.angle_e,
                    rate_n=est.rate_n - eq.rate_n,
                    rate_e=est.rate_e - eq.rate_e,
                )
            offset = swing.offset_step(offset, est if damp else None, sp, dt)
            shifted = replace(
                target, pos=(target.pos[0] + offset.n, target.pos[1] + offset.e, target.pos[2])
            )
        ramping = ref_d != target_d
        pid, cmd = laws.step(st2.pid, shifted, m, lp, dt, (False, False, ramping))
        st2 = _with(st2, pid=pid, target=target)
    st2 = _with(st2, offset=offset)

    sticks = laws.to_sticks(cmd, lp)
    since_arm_s = (now_ns - st2.armed_ns) / 1e9
    switch_low = arming and since_arm_s % ARM_RETRY_S >= ARM_RETRY_S - ARM_TOGGLE_S
    aux = {c.arm_channel: round(c.arm_us if st2.armed and not switch_low else c.disarm_us)}
    keep = 1 + math.ceil(c.rc_echo_s * c.rate_hz)  # this frame and those of rc_echo_s before
    recent = (*st2.sent_recent[1 - keep :], sticks) if keep > 1 else (sticks,)
    st2 = _with(st2, last_cmd=cmd, sent=sticks, sent_recent=recent, last_now_ns=now_ns)
    eff_sp: Vec3 | None = None
    if MODE_TABLE[st2.mode].holds_position and target is not None:
        eff_sp = (target.pos[0] + offset.n, target.pos[1] + offset.e, target.pos[2])
    out = Outputs(
        sticks=sticks,
        aux=aux,
        mode=st2.mode,
        armed=st2.armed,
        setpoint=eff_sp,
        target=target,
        swing=est,
        swing_offset=(offset.n, offset.e),
        flags=tuple(sorted(w.flags)),
        events=tuple(w.events),
        rejects=tuple(w.rejects),
        command=cmd,
        swing_source=choice.source,
        swing_choice=choice,
        pendulum=ident,
        cable_length_m=sp.cable_length_m,
    )
    return st2, out


ATT_CHECK_TAU_S = 0.5  # the attitude check's low-pass


def _attitude_check(
    w: _Step,
    m: Measured,
    est: swing.SwingEstimate | None,
    pose_ok: bool,
    have_attitude: bool,
    dt: float,
) -> bool:
    """Update the check that the FC's attitude explains the vehicle's acceleration
    (:func:`loadcam.control.safety.attitude_check`); True (flag ``attitude_mismatch``) while
    it has failed for ``attitude_mismatch_s``. Only armed, with a fresh pose velocity."""
    c = w.cfg.control
    st = w.st
    if c.attitude_mismatch_m_s2 <= 0 or not (st.armed and pose_ok and have_attitude):
        if st.att_check.v_n is not None:
            w.st = _with(st, att_check=safety.AttitudeCheck())
        return False
    if m.vel is None:
        return False
    mu = w.cfg.swing.mass_ratio
    a_n, a_e = laws.accel_from_tilt(m.roll, m.pitch, m.yaw)
    s_n, s_e = (math.sin(est.angle_n), math.sin(est.angle_e)) if est is not None else (0.0, 0.0)
    predicted = ((1 + mu) * a_n + mu * laws.G * s_n, (1 + mu) * a_e + mu * laws.G * s_e)
    chk = safety.attitude_check(
        st.att_check, (m.vel[0], m.vel[1]), predicted, ATT_CHECK_TAU_S, c.attitude_mismatch_m_s2, dt
    )
    w.st = _with(st, att_check=chk)
    if chk.over_s >= c.attitude_mismatch_s and chk.over_s > 0:
        w.flags.add("attitude_mismatch")
        return True
    return False


def _swing_source(
    w: _Step, est: swing.SwingEstimate | None, inp: Inputs, m: Measured, dt: float
) -> tuple[swing.SwingEstimate | None, fallback.Choice]:
    """Vision's estimate when there is one, else the best camera-free estimate within its
    error bound (:func:`loadcam.estimate.fallback.select`), else none."""
    p = w.cfg.estimate
    if p is None:
        return est, fallback.Choice("none" if est is None else "vision")
    st, pose = w.st, w.st.pose
    sent = st.sent
    st_est, model, choice = fallback.select(
        st.estimator,
        p,
        w.now,
        vision=est,
        pose_t_ns=None if pose is None else (pose.t_ns if pose.t_ns is not None else pose.rx_ns),
        vel=None if pose is None else pose.vel,
        attitude=(m.roll, m.pitch, m.yaw),
        sent=None if sent is None else (sent.roll_us, sent.pitch_us, sent.throttle_us),
        dt=dt,
    )
    w.st = _with(st, estimator=st_est)
    chosen = est if choice.source == "vision" else None
    if model is not None:  # a prediction, never a measurement: flagged bridged
        chosen = swing.SwingEstimate(
            model.angle_n, model.angle_e, model.rate_n, model.rate_e, model.age_s, True
        )
    if choice.source == "model":
        w.flags.add(f"swing_model_{choice.model}")
    if choice.past_bound:
        w.flags.add("swing_model_past_bound")
    if choice.extrapolating:
        w.flags.add("swing_model_extrapolating")
    return chosen, choice


def _with_velocity(new: PoseSample, last: PoseSample | None) -> PoseSample:
    """A pose source without velocity (many mocap bridges): the velocity by difference of
    consecutive poses, timed by the sender's stamps when both have them (no network
    jitter), else by arrival; the laws filter it (``d_filter_s``)."""
    if new.vel is not None or last is None:
        return new
    if new.t_ns is not None and last.t_ns is not None:
        dt = (new.t_ns - last.t_ns) / 1e9
    else:
        dt = (new.rx_ns - last.rx_ns) / 1e9
    if not 0.001 <= dt <= 0.5:
        return new
    vel = tuple((new.pos[i] - last.pos[i]) / dt for i in range(3))
    return replace(new, vel=(vel[0], vel[1], vel[2]))


def _take_load(
    w: _Step, load: LoadSample | None, now_ns: int, sp: swing.SwingParams
) -> ControllerState:
    st = w.st
    if load is None or (load.seq, load.rx_ns) == st.load_seen:
        return st
    st = _with(st, load_seen=(load.seq, load.rx_ns))
    if not load.valid or load.load_ned is None:
        return st
    angles = swing.angles_from_load(load.load_ned)
    if angles is None:
        w.rejects.append("bad_load")
        return st
    t_cap = load.t_capture_ns
    if not (now_ns - 2_000_000_000 <= t_cap <= now_ns):
        # not this host's clock, or nonsense: use the arrival time, and count it
        w.rejects.append("load_clock")
        t_cap = load.rx_ns
    st = _with(st, load_valid_ns=load.rx_ns, load_angles=angles)
    reason = None
    if sp.estimator == "kalman":
        flt, reason = swing.measure(st.swing_filter, t_cap, angles[0], angles[1], sp)
        if reason:
            w.rejects.append(f"load_{reason}")
        st = _with(st, swing_filter=flt)
    if reason is None:  # what the filter refused (a false blob) would mislead the fit too
        ident = pendulum.update(
            st.ident, t_cap, angles[0], angles[1], w.cfg.ident, w.cfg.swing.cable_length_m
        )
        st = _with(st, ident=ident)
    return st


def _arm(w: _Step, arm: bool, m: Measured, pose_ok: bool, pilot_ok: bool) -> None:
    st = w.st
    if arm == st.armed:
        return
    if arm:
        spec = MODE_TABLE[st.mode]
        if spec.needs_pose and not pose_ok:
            w.rejects.append("arm_needs_pose")
            return
        if st.mode == "manual" and not pilot_ok:
            w.rejects.append("arm_needs_pilot")
            return
        if st.mode == "failsafe":
            w.rejects.append("arm_in_failsafe")
            return
        if spec.holds_position:  # hold where the vehicle is at arming, from scratch
            st = _with(w._fresh_hold(st, m), traj_t0_ns=w.now, traj_start=m.pos)
        st = _with(st, armed=True, fc_seen_armed=False, armed_ns=w.now)
    else:
        st = _with(st, armed=False)
    w.st = st
    w.events.append(Event(w.now, "arm", str(not arm).lower(), str(arm).lower(), "bus"))


def _learned_hover_us(st: ControllerState, p: ControlParams) -> float:
    """The hover throttle the vertical integrator has learned (config value at start)."""
    a_d = p.z.ki * st.pid.axes[2].integral
    return laws.clamp(
        laws.throttle_from_accel(a_d, 0.0, 0.0, p), p.min_throttle_us, p.max_throttle_us
    )


def _slewed(
    cmd: AttitudeCommand, last: AttitudeCommand | None, p: ControlParams, dt: float
) -> AttitudeCommand:
    if last is None:
        return cmd
    step = p.max_tilt_rate_rad_s * dt
    thr_step = p.max_throttle_rate_us_s * dt
    return AttitudeCommand(
        laws.clamp(cmd.roll, last.roll - step, last.roll + step),
        laws.clamp(cmd.pitch, last.pitch - step, last.pitch + step),
        cmd.yaw_rate,
        laws.clamp(cmd.throttle_us, last.throttle_us - thr_step, last.throttle_us + thr_step),
    )
