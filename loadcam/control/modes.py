"""Flight modes as data (thesis table 7.5), plus the internal failsafe.

One controller serves every mode; a mode only says which parts of it run. The modes a
pilot or the ground can select are docs/design.md §3's ``control/mode`` names; ``failsafe`` is
entered by the controller itself (pose lost, manual input lost) and left by a pilot's
stick input, a mode request, or the pose coming back (to ``position_hold``).
"""

from __future__ import annotations

from dataclasses import dataclass

from loadcam.schema import SELECTABLE_MODES, Mode


@dataclass(frozen=True)
class ModeSpec:
    name: Mode
    automatic: bool  # loadcam computes the sticks (else: the pilot's, or failsafe's)
    holds_position: bool  # the position controller runs
    swing_damping: bool  # eqs 7.34/7.35 move the setpoint (trajectory: when it asks)
    follows_trajectory: bool
    needs_pose: bool
    selectable: bool
    description: str


MODE_TABLE: dict[str, ModeSpec] = {  # keyed by Mode (a str)
    m.name: m
    for m in (
        ModeSpec(
            Mode.MANUAL,
            False,
            False,
            False,
            False,
            False,
            True,
            "the pilot flies (the FC self-levels roll and pitch); loadcam passes sticks through",
        ),
        ModeSpec(
            Mode.POSITION_HOLD,
            True,
            True,
            False,
            False,
            True,
            True,
            "holds the position, heading and height (the setpoint)",
        ),
        ModeSpec(
            Mode.SWING_FREE_LOITER,
            True,
            True,
            True,
            False,
            True,
            True,
            "holds the position and damps the load's swing (eq 7.34)",
        ),
        ModeSpec(
            Mode.SWING_FREE_TRAJECTORY,
            True,
            True,
            True,
            True,
            True,
            True,
            "tracks a trajectory while damping the swing (eq 7.35)",
        ),
        ModeSpec(
            Mode.FAILSAFE,
            True,
            False,
            False,
            False,
            False,
            False,
            "level attitude, hover throttle, then a slow descent (inputs lost)",
        ),
    )
}

assert set(MODE_TABLE) == set(Mode)
assert all(MODE_TABLE[m].selectable == (m in SELECTABLE_MODES) for m in Mode)


def switch_band(value_us: float, n_positions: int) -> int:
    """Which of ``n_positions`` evenly split bands of 1000..2000 µs a switch value is in."""
    frac = (value_us - 1000.0) / 1000.0
    return min(max(int(frac * n_positions), 0), n_positions - 1)
