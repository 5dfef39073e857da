"""The scripted scenarios of ``loadcam sim`` as data (thesis §7.5).

Every scenario runs the same phases on the simulator's clock:

1. ``setup``: the vehicle stands landed under its start point, the load on the ground;
   the script puts ``control/mode`` = position_hold and ``control/arm``; once the flight
   controller reports armed, ``control/setpoint`` = the start point (1.8 m up by default):
   the vehicle takes off, lifts the load off the ground and hovers there (within
   ``NEAR_M``, slower than ``STILL_M_S``). The hover from then on is what the report
   measures (``t_release_s``).
2. ``settle``: ``settle_s`` of hover in the scenario's hold mode (swing-free loiter, or
   position hold without swing-free control).
3. ``manoeuvre``: the step (a new ``control/setpoint``), the push on the load, or the
   trajectory (``control/trajectory`` + mode swing_free_trajectory, ``laps`` periods).
   Steps and pushes are instants: their manoeuvre phase is empty.
4. ``after``: ``after_s`` of hold at the end point; the residual swing is measured
   5 s into it.

``size_m`` is the step length (north), the circle's radius or the lemniscate's ``a``
(north extent ``±a·sqrt2``). Trajectories are centred so they begin where the vehicle
hovers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

from loadcam.control import trajectory as tj

KINDS = ("step", "push", "circle", "figure8")
ARM_TIMEOUT_S = 8.0
TAKEOFF_TIMEOUT_S = 8.0  # per attempt
TAKEOFF_ATTEMPTS = 3
NEAR_M = 0.1  # "at the start point": within this distance...
STILL_M_S = 0.2  # ...and slower than this
COMMAND_GAP_S = 0.2  # between a trajectory put and the mode put that starts it


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str
    swing_free: bool
    description: str
    size_m: float = 1.0
    period_s: float = 0.0
    laps: float = 0.0
    settle_s: float = 3.0
    after_s: float = 10.0
    push_ned_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    push_s: float = 0.0
    # camera frames withheld from ``dropout_at_s`` after the manoeuvre starts, for ``dropout_s``
    dropout_at_s: float = 0.0
    dropout_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"scenario kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind in ("circle", "figure8") and (self.period_s <= 0 or self.laps <= 0):
            raise ValueError(f"{self.name}: a trajectory needs period_s > 0 and laps > 0")
        if self.after_s < 5.0:
            raise ValueError(f"{self.name}: after_s must be >= 5 s (residual swing at 5 s)")

    @property
    def manoeuvre_s(self) -> float:
        """How long the manoeuvre phase lasts (0 for a step or a push)."""
        if self.kind in ("circle", "figure8"):
            return self.period_s * self.laps
        return self.push_s if self.kind == "push" else 0.0

    @property
    def hold_mode(self) -> str:
        return "swing_free_loiter" if self.swing_free else "position_hold"


CAMERA_OFF_S = (5, 10, 30)
CAMERA_OFF_FIGURE8_AT_S = 4.0  # into the figure-of-eight's manoeuvre (lead-in done)


def _camera_off_scenarios() -> list[Scenario]:
    """Issue 13's evaluation: the camera off for 5, 10 and 30 s during the step (from the
    step on) and during the figure-of-eight (from 4 s into it), swing-free control on; and
    the long figure-of-eight without swing-free control the 30 s window is compared with.
    The swing term then runs on the camera-free estimate (loadcam.estimate) or is off."""
    out = []
    for off in CAMERA_OFF_S:
        out.append(
            Scenario(
                f"step_camera_off_{off}",
                "step",
                True,
                f"the swing-free 1 m step with the camera off for {off} s from the step on",
                after_s=max(10.0, off + 5.0),
                dropout_at_s=0.0,
                dropout_s=float(off),
            )
        )
        laps = 2.0 if off <= 10 else 5.0
        out.append(
            Scenario(
                f"figure8_camera_off_{off}",
                "figure8",
                True,
                f"the swing-free figure of eight with the camera off for {off} s, "
                f"{CAMERA_OFF_FIGURE8_AT_S:g} s into it",
                period_s=8.0,
                laps=laps,
                dropout_at_s=CAMERA_OFF_FIGURE8_AT_S,
                dropout_s=float(off),
            )
        )
    out.append(
        Scenario(
            "figure8_long_no_swing_free",
            "figure8",
            False,
            "five laps of the figure of eight without swing-free control (the 30 s "
            "camera-off run's baseline)",
            period_s=8.0,
            laps=5.0,
        )
    )
    return out


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "step",
            "step",
            True,
            "thesis §7.5.1: 1 m step north at 1.8 m height, swing-free loiter",
        ),
        Scenario(
            "step_no_swing_free",
            "step",
            False,
            "the same 1 m step in plain position hold (no swing-free control)",
        ),
        Scenario(
            "loiter_push",
            "push",
            True,
            "swing-free loiter after a 0.6 N, 0.2 s push east on the load",
            push_ned_n=(0.0, 0.6, 0.0),
            push_s=0.2,
        ),
        Scenario(
            "circle",
            "circle",
            True,
            "thesis fig 7.34: 1 m radius circle, 5 s period, swing-free trajectory",
            period_s=5.0,
            laps=3.0,
        ),
        Scenario(
            "circle_no_swing_free",
            "circle",
            False,
            "thesis fig 7.33: the same circle without swing-free control",
            period_s=5.0,
            laps=3.0,
        ),
        Scenario(
            "figure8",
            "figure8",
            True,
            "thesis fig 7.36: lemniscate a = 1 m, 8 s period, swing-free trajectory",
            period_s=8.0,
            laps=2.0,
        ),
        Scenario(
            "figure8_no_swing_free",
            "figure8",
            False,
            "thesis fig 7.35: the same figure of eight without swing-free control",
            period_s=8.0,
            laps=2.0,
        ),
        *_camera_off_scenarios(),
        Scenario(
            "camera_dropout",
            "step",
            True,
            "the swing-free step with the camera silent for 1 s, 0.5 s after the step",
            dropout_at_s=0.5,
            dropout_s=1.0,
        ),
    )
}

# The pairs whose swing the report compares (with, without swing-free control).
COMPARISONS: dict[str, tuple[str, str]] = {
    "step": ("step", "step_no_swing_free"),
    "circle": ("circle", "circle_no_swing_free"),
    "figure8": ("figure8", "figure8_no_swing_free"),
}
# camera-off runs and the run without swing-free control whose swing they are compared with
# over the same window (the camera-off window, relative to the manoeuvre's start)
CAMERA_OFF_BASELINES: dict[str, str] = {
    **{f"step_camera_off_{s}": "step_no_swing_free" for s in CAMERA_OFF_S},
    **{f"figure8_camera_off_{s}": "figure8_no_swing_free" for s in CAMERA_OFF_S if s <= 10},
    "figure8_camera_off_30": "figure8_long_no_swing_free",
}


def get(name: str) -> Scenario:
    """The scenario called ``name``; ValueError naming the known ones otherwise."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(
            f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)}, all)"
        ) from None


# --------------------------------------------------------------------------- the script
#
# A scenario runs as a generator of actions; the driver (real time: ``runner``; simulated
# clock: ``fast``) carries each out and sends back the simulated time it was done at.

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Put:
    """Publish ``fields`` on ``topic`` (a ground command, docs/design.md §3)."""

    topic: str
    fields: dict[str, Any]


@dataclass(frozen=True)
class WaitUntil:
    """Let the simulation run until simulated time ``t_s`` (``armed``: until the flight
    controller is armed; ``near_ned_m``: until the vehicle hovers there, within
    ``NEAR_M`` and ``STILL_M_S``; both give up after ``timeout_s``, failing the run when
    ``fail``)."""

    t_s: float = 0.0
    label: str = ""
    armed: bool = False
    near_ned_m: tuple[float, float, float] | None = None  # until hovering there
    timeout_s: float = 0.0
    fail: bool = True  # on timeout: stop the run (True) or go on with the script


@dataclass(frozen=True)
class Control:
    """Set one of the world's :class:`~loadcam.sim.world.Controls` (held, phase, ...)."""

    name: str
    value: Any = field(compare=False)


@dataclass(frozen=True)
class Mark:
    """Record the current simulated time in the run's metadata under ``name``."""

    name: str


Action = Put | WaitUntil | Control | Mark


def trajectory_reference(
    s: Scenario, start: Vec3, t_start: float, lead_in_s: float
) -> tuple[Callable[[float], Vec3], Vec3]:
    """The trajectory's reference against simulated time as the controller's trajectory
    functions define it (``loadcam.control.trajectory``, lead-in included, started at
    ``t_start``) and its centre, placed so the trajectory begins at ``start``."""

    offset = s.size_m if s.kind == "circle" else s.size_m * math.sqrt(2.0)
    center = (start[0] - offset, start[1], start[2])
    spec = tj.TrajectorySpec(s.kind, center, s.size_m, s.period_s)

    def ref(t: float) -> Vec3:
        if t < t_start:
            return start
        p = tj.with_lead_in(spec, start, lead_in_s, t - t_start).pos
        return (float(p[0]), float(p[1]), float(p[2]))

    return ref, center


def script(s: Scenario, start: Vec3, lead_in_s: float) -> Generator[Action, float, None]:
    """The scenario's actions (module docstring); each ``yield`` returns the simulated
    time after the action."""
    yield Put("control/mode", {"mode": "position_hold"})
    yield Put("control/arm", {"arm": True})
    t = yield WaitUntil(label="arming", armed=True, timeout_s=ARM_TIMEOUT_S)
    # arming holds where the vehicle stands; then the take-off to the start point
    t = yield WaitUntil(t + COMMAND_GAP_S, "arming")
    yield Control("held", False)
    for attempt in range(TAKEOFF_ATTEMPTS):
        # (re)sent: a controller that fell back to a fresh hold elsewhere (e.g. after a
        # stale pose) is sent to the start point again, as an operator would
        yield Put("control/setpoint", {"pos_ned_m": list(start)})
        t = yield WaitUntil(
            label="take-off",
            near_ned_m=start,
            timeout_s=TAKEOFF_TIMEOUT_S,
            fail=attempt == TAKEOFF_ATTEMPTS - 1,
        )
    yield Control("phase", "settle")
    t = yield Mark("t_release_s")
    yield Put("control/mode", {"mode": s.hold_mode})
    yield Put("control/setpoint", {"pos_ned_m": list(start)})
    t = yield WaitUntil(t + s.settle_s, "settle")

    t0 = yield Mark("t_manoeuvre_start_s")
    # the camera's off and on times (relative to the manoeuvre's start), carried out by
    # ``wait`` whenever one falls before the time it waits for
    camera: list[tuple[float, bool, str]] = []
    if s.dropout_s > 0:
        camera = [
            (t0 + s.dropout_at_s, False, "t_dropout_start_s"),
            (t0 + s.dropout_at_s + s.dropout_s, True, "t_dropout_end_s"),
        ]

    def wait(t_until: float, label: str) -> Generator[Action, float, float]:
        while camera and camera[0][0] <= t_until:
            t_cam, on, mark = camera.pop(0)
            yield WaitUntil(t_cam, label)
            yield Control("camera_on", on)
            yield Mark(mark)
        return (yield WaitUntil(t_until, label))

    end: Vec3 = start
    if s.kind == "step":
        end = (start[0] + s.size_m, start[1], start[2])
        yield Control("reference", lambda t, a=t0, p=end: p if t >= a else start)
        yield Put("control/setpoint", {"pos_ned_m": list(end)})
    elif s.kind == "push":
        yield Control("phase", "manoeuvre")
        yield Control("push_ned_n", s.push_ned_n)
        yield Control("push_until_s", t0 + s.push_s)
        yield WaitUntil(t0 + s.push_s, "push")
    else:
        yield Control("phase", "manoeuvre")
        _, center = trajectory_reference(s, start, math.inf, lead_in_s)
        yield Put(
            "control/trajectory",
            {
                "kind": s.kind,
                "center_ned_m": list(center),
                "size_m": s.size_m,
                "period_s": s.period_s,
                "swing_free": s.swing_free,
            },
        )
        t = yield from wait(t0 + COMMAND_GAP_S, "manoeuvre")
        ref, _ = trajectory_reference(s, start, t, lead_in_s)
        yield Control("reference", ref)
        yield Put("control/mode", {"mode": "swing_free_trajectory"})
        t = yield from wait(t + lead_in_s + s.manoeuvre_s, "manoeuvre")
        end = ref(t)
        yield Control("reference", lambda _t, p=end: p)
        yield Put("control/setpoint", {"pos_ned_m": list(end)})
        yield Put("control/mode", {"mode": s.hold_mode})
    t_end = yield Mark("t_manoeuvre_end_s")
    yield Control("phase", "after")
    t = yield from wait(t_end + s.after_s, "after")
    if camera:  # a window past the end: the camera back on before the disarm
        yield Control("camera_on", True)
        yield Mark("t_dropout_end_s")
    yield Mark("t_stop_s")
    yield Control("phase", "disarm")
    yield Put("control/arm", {"arm": False})
    yield WaitUntil(t + 0.3, "disarm")
