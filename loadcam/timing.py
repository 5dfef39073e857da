"""Loop timing on the monotonic clock: one rate keeper that sleeps to the next period and
reports lag (overruns) instead of busy-waiting (after openpilot's ``common/realtime.py``);
for the real-time loops (the SITL bridge, ``loadcam control``) what can make them late:
the garbage collector (:class:`GcPauses`, :func:`freeze_heap`) and the host
(:class:`StallMeter`: hypervisor steal, or waiting on the run queue)."""

from __future__ import annotations

import contextlib
import gc
import os
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path


def now_ns() -> int:
    """CLOCK_MONOTONIC in ns: the only clock loadcam stamps messages with."""
    return time.monotonic_ns()


class RateKeeper:
    """Keeps a loop at ``rate_hz``. ``keep_time()`` sleeps until the next tick and returns
    True when the loop was late by more than ``lag_tolerance`` of a period (an overrun)."""

    def __init__(
        self,
        rate_hz: float,
        *,
        lag_tolerance: float = 0.5,
        clock: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period_ns = int(1e9 / rate_hz)
        self._clock = clock
        self._sleep = sleep
        self._tolerance_ns = int(self.period_ns * lag_tolerance)
        self._next = clock() + self.period_ns
        self.frame = 0
        self.overruns = 0
        self.lag_s = 0.0

    def keep_time(self) -> bool:
        self.frame += 1
        now = self._clock()
        remaining = self._next - now
        self.lag_s = max(0.0, -remaining / 1e9)
        if remaining > 0:
            self._sleep(remaining / 1e9)
        late = remaining < -self._tolerance_ns
        if late:
            self.overruns += 1
            # Do not try to catch up a backlog of ticks: restart the schedule from now.
            self._next = self._clock() + self.period_ns
        else:
            self._next += self.period_ns
        return late


# ------------------------------------------------------------------ why a real-time loop stalled


def freeze_heap() -> None:
    """Collect once, then move every object alive now out of the collector's reach
    (``gc.freeze``): a long-running loop calls it when its start-up is done, so later
    full collections walk only what the loop itself allocates (a full collection of a
    freshly imported loadcam process takes ~10 ms on a loaded 2-core host)."""
    gc.collect()
    gc.freeze()


class GcPauses:
    """Times the cyclic garbage collector's runs in this process (``gc.callbacks``):
    ``count``, ``max_ms``, ``total_ms``. :meth:`close` unhooks it."""

    def __init__(self, clock: Callable[[], int] = time.perf_counter_ns) -> None:
        self._clock = clock
        self._t0 = 0
        self.count = 0
        self.max_ms = 0.0
        self.total_ms = 0.0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, _info: dict[str, int]) -> None:
        if phase == "start":
            self._t0 = self._clock()
            return
        ms = (self._clock() - self._t0) / 1e6
        self.count += 1
        self.total_ms += ms
        self.max_ms = max(self.max_ms, ms)

    def as_dict(self) -> dict[str, float]:
        return {
            "gc_collections": self.count,
            "gc_max_pause_ms": round(self.max_ms, 2),
            "gc_total_ms": round(self.total_ms, 1),
        }

    def close(self) -> None:
        with contextlib.suppress(ValueError):
            gc.callbacks.remove(self._callback)


STALL_CAUSES = ("steal", "runnable", "other")
STEAL_EVENT_S = 0.03  # steal on one CPU between two readings that counts as an event


def rt_share(proc: str = "/proc/sys/kernel") -> float | None:
    """The share of each CPU the kernel lets real-time tasks use per period
    (``sched_rt_runtime_us / sched_rt_period_us``; 0.95 by default); None where it is not
    capped (-1) or not Linux. Past it, every SCHED_FIFO task of that CPU waits for the
    next period: the bridge, the firmware and the controller together."""
    try:
        runtime = int(Path(proc, "sched_rt_runtime_us").read_text())
        period = int(Path(proc, "sched_rt_period_us").read_text())
    except (OSError, ValueError):
        return None
    return None if runtime < 0 or period <= 0 else runtime / period


def _read_steal_s() -> list[float] | None:
    """Per-CPU steal time, s (``/proc/stat``: time the hypervisor ran something else while
    this guest's virtual CPU had work); None where the file is not Linux's."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            lines = [ln.split() for ln in f if ln.startswith("cpu") and ln[3:4].isdigit()]
        tick = os.sysconf("SC_CLK_TCK")
        return [int(v[8]) / tick for v in lines]
    except (OSError, ValueError, IndexError):
        return None


def _read_wait_s() -> float | None:
    """This thread's time runnable but not running, s (``/proc/thread-self/schedstat``)."""
    try:
        with open("/proc/thread-self/schedstat", encoding="ascii") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, ValueError, IndexError):
        return None


class StallMeter:
    """Says why a real-time loop missed its time. The loop calls :meth:`sample` every
    period (it reads the kernel's counters at most every ``every_s`` and keeps the last
    ``keep`` readings) and :meth:`explain` once it measured a gap; the cause, judged from
    the readings since the gap began, is counted in ``counts``:

    * ``steal``: a virtual CPU of this host lost at least half the gap to the hypervisor
      (``/proc/stat`` steal) — no priority inside the guest helps; a sleeping task whose
      wake-up timer sits on that CPU waits for it too;
    * ``runnable``: this thread was ready to run for at least half the gap but was not run
      (a higher-priority task, or the kernel's real-time throttling:
      ``kernel.sched_rt_runtime_us`` caps real-time tasks' share of each CPU);
    * ``other``: neither (a blocking call, a collector pause, the peer's reply late).

    ``read_steal``/``read_wait`` are handed in so a test can play the kernel."""

    def __init__(
        self,
        *,
        every_s: float = 0.05,
        keep: int = 64,
        clock: Callable[[], int] = time.monotonic_ns,
        read_steal: Callable[[], list[float] | None] = _read_steal_s,
        read_wait: Callable[[], float | None] = _read_wait_s,
    ) -> None:
        self._every_ns = int(every_s * 1e9)
        self._clock = clock
        self._read_steal = read_steal
        self._read_wait = read_wait
        self._readings: deque[tuple[int, list[float] | None, float | None]] = deque(maxlen=keep)
        self.counts = dict.fromkeys(STALL_CAUSES, 0)
        self.worst: tuple[float, str] = (0.0, "")  # the longest explained gap (s) and its cause
        self.steal_events = 0  # times a CPU was taken for >= STEAL_EVENT_S (while sampled)
        self.longest_steal_s = 0.0
        self._burst: list[float] = []

    def steal_s(self) -> float | None:
        """All CPUs' steal time so far, s (None where the host does not say)."""
        steal = self._read_steal()
        return None if steal is None else sum(steal)

    def sample(self, force: bool = False) -> None:
        now = self._clock()
        if force or not self._readings or now - self._readings[-1][0] >= self._every_ns:
            steal = self._read_steal()
            last = self._readings[-1][1] if self._readings else None
            self._readings.append((now, steal, self._read_wait()))
            if steal is not None and last is not None and len(steal) == len(last):
                self._count_steal(steal, last)

    def _count_steal(self, steal: list[float], last: list[float]) -> None:
        """Steal events: a CPU losing >= ``STEAL_EVENT_S`` between two readings starts one
        (if it was not in one already); its length is the steal until a quieter reading."""
        if len(self._burst) != len(steal):
            self._burst = [0.0] * len(steal)
        for cpu, (a, b) in enumerate(zip(last, steal, strict=True)):
            if b - a >= STEAL_EVENT_S:
                if self._burst[cpu] == 0.0:
                    self.steal_events += 1
                self._burst[cpu] += b - a
                self.longest_steal_s = max(self.longest_steal_s, self._burst[cpu])
            else:
                self._burst[cpu] = 0.0

    def explain(self, gap_s: float) -> str:
        """The cause of a gap of ``gap_s`` that ended just now (counted)."""
        self.sample(force=True)
        now, steal1, wait1 = self._readings[-1]
        began = now - int(gap_s * 1e9)
        # The newest reading from before the gap began (else the oldest kept).
        _, steal0, wait0 = next(
            (r for r in reversed(self._readings) if r[0] <= began), self._readings[0]
        )
        cause = "other"
        if steal0 is not None and steal1 is not None and len(steal0) == len(steal1):
            lost = max((b - a for a, b in zip(steal0, steal1, strict=True)), default=0.0)
            if lost >= 0.5 * gap_s:
                cause = "steal"
        waited = wait1 - wait0 if wait0 is not None and wait1 is not None else 0.0
        if cause == "other" and waited >= 0.5 * gap_s:
            cause = "runnable"
        self.counts[cause] += 1
        if gap_s > self.worst[0]:
            self.worst = (gap_s, cause)
        return cause
