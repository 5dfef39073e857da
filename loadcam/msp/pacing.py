"""Pace a control loop to what the MSP link delivers, instead of overrunning it.

A flight controller answers MSP at a fixed rate: Betaflight handles one command per run of
its serial task (``serial_update_rate_hz``, default 100; ``src/main/msp/msp_serial.c``),
on a UART as in SITL, where the TCP thread also sends replies in 10 ms batches. A loop
that asks for more cycles than that does not get them: each cycle waits for the FC, the
loop falls behind its schedule and counts an overrun every tick (measured on a Betaflight
SITL: 46-47 cycles/s at a configured 100 Hz, ~47 overruns a second).

:class:`LinkPacer` measures how long each MSP cycle takes and, once a window of cycles
shows the link cannot keep ``rate_hz``, lowers the loop rate to what it delivers (with a
margin, so the loop has slack for the rest of its work), and raises it again when the link
gets faster. The loop shows ``rate_hz`` and ``limited`` in its status.
"""

from __future__ import annotations

import math


class LinkPacer:
    """Proposes a loop rate from the measured duration of MSP cycles.

    ``update(cycle_s, now_s)`` once per loop; returns True when :attr:`rate_hz` changed (the
    caller restarts its rate keeper). Rates move only by more than ``hysteresis`` and are
    re-evaluated once per ``window_s``; never below ``min_hz`` or above ``configured_hz``.
    """

    def __init__(
        self,
        configured_hz: float,
        *,
        min_hz: float = 10.0,
        margin: float = 0.9,
        window_s: float = 1.0,
        hysteresis: float = 0.1,
    ) -> None:
        if not (configured_hz > 0 and math.isfinite(configured_hz)):
            raise ValueError(f"configured_hz must be > 0, got {configured_hz}")
        if not 0.1 <= margin <= 1.0:
            raise ValueError(f"margin must be in 0.1..1, got {margin}")
        self.configured_hz = float(configured_hz)
        self.min_hz = min(min_hz, self.configured_hz)
        self.margin = margin
        self.window_s = window_s
        self.hysteresis = hysteresis
        self.rate_hz = self.configured_hz
        self.capacity_hz: float | None = None  # cycles/s the link delivered, last window
        self.changes = 0
        self._sum_s = 0.0
        self._n = 0
        self._window_start: float | None = None

    @property
    def limited(self) -> bool:
        """True while the loop runs below its configured rate because of the link."""
        return self.rate_hz < self.configured_hz

    def update(self, cycle_s: float, now_s: float) -> bool:
        if not (cycle_s >= 0 and math.isfinite(cycle_s)):
            return False
        if self._window_start is None:
            self._window_start = now_s
        self._sum_s += cycle_s
        self._n += 1
        if now_s - self._window_start < self.window_s or self._sum_s <= 0:
            return False
        self.capacity_hz = self._n / self._sum_s
        self._sum_s, self._n, self._window_start = 0.0, 0, now_s
        target = max(self.min_hz, min(self.configured_hz, self.capacity_hz * self.margin))
        if target == self.rate_hz:
            return False
        small = abs(target - self.rate_hz) <= self.hysteresis * self.rate_hz
        if small and target != self.configured_hz:
            return False
        self.rate_hz = target
        self.changes += 1
        return True

    def text(self) -> str:
        """``100 Hz`` or ``paced to 42 Hz of 100 (link delivers 47 cycles/s)``."""
        if not self.limited:
            return f"{self.rate_hz:.0f} Hz"
        cap = f" (link delivers {self.capacity_hz:.0f} cycles/s)" if self.capacity_hz else ""
        return f"paced to {self.rate_hz:.0f} Hz of {self.configured_hz:.0f}{cap}"
