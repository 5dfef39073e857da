"""The loop rate keeper, on a fake clock: it sleeps to the next tick and counts overruns;
why a real-time loop stalled (the kernel played by a fake), the collector's pauses."""

import gc

import pytest

from loadcam.timing import GcPauses, RateKeeper, StallMeter, freeze_heap, rt_share


class FakeClock:
    def __init__(self) -> None:
        self.t = 0
        self.slept: list[float] = []

    def __call__(self) -> int:
        return self.t

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.t += round(s * 1e9)


def test_sleeps_to_the_next_tick_and_counts_overruns():
    clock = FakeClock()
    rk = RateKeeper(100.0, clock=clock, sleep=clock.sleep)
    clock.t += 3_000_000  # 3 ms of work
    assert rk.keep_time() is False
    assert clock.slept[-1] == pytest.approx(0.007)
    assert clock.t == 10_000_000
    clock.t += 25_000_000  # a 25 ms loop body: late by 15 ms > half a period
    assert rk.keep_time() is True
    assert rk.overruns == 1 and rk.lag_s == pytest.approx(0.015)
    # the schedule restarts from now instead of racing through the missed ticks
    clock.t += 1_000_000
    assert rk.keep_time() is False
    assert clock.t == 45_000_000
    assert rk.frame == 3


def test_small_lag_is_not_an_overrun_and_bad_rate_is_refused():
    clock = FakeClock()
    rk = RateKeeper(100.0, clock=clock, sleep=clock.sleep)
    clock.t += 13_000_000  # 3 ms late: within the tolerance
    assert rk.keep_time() is False and rk.overruns == 0
    with pytest.raises(ValueError, match="rate_hz must be > 0"):
        RateKeeper(0.0)


# ---- why a real-time loop stalled (StallMeter, GcPauses, freeze_heap)


class FakeKernel:
    """Per-CPU steal and this thread's run-queue wait, as /proc would say them."""

    def __init__(self) -> None:
        self.steal = [0.0, 0.0]
        self.wait = 0.0

    def read_steal(self) -> list[float] | None:
        return list(self.steal)

    def read_wait(self) -> float | None:
        return self.wait


def _meter(clock: FakeClock, kernel: FakeKernel) -> StallMeter:
    return StallMeter(
        every_s=0.05, clock=clock, read_steal=kernel.read_steal, read_wait=kernel.read_wait
    )


@pytest.mark.parametrize(
    ("steal_cpu1_s", "wait_s", "want"),
    [
        (0.10, 0.0, "steal"),  # the hypervisor took CPU 1 for the whole gap
        (0.0, 0.09, "runnable"),  # ready, not run: throttled or a higher priority
        (0.02, 0.02, "other"),  # neither explains a 100 ms gap
        (0.06, 0.09, "steal"),  # steal is named first
    ],
)
def test_stall_meter_names_the_cause_of_a_gap(steal_cpu1_s: float, wait_s: float, want: str):
    clock, kernel = FakeClock(), FakeKernel()
    meter = _meter(clock, kernel)
    for _ in range(10):  # a loop at 100 Hz samples every 50 ms
        meter.sample()
        clock.t += 10_000_000
    began = clock.t
    kernel.steal[1] += steal_cpu1_s
    kernel.wait += wait_s
    clock.t = began + 105_000_000
    meter.sample()  # the loop's next period samples first: after the gap
    assert meter.explain(0.105) == want
    assert meter.counts[want] == 1 and sum(meter.counts.values()) == 1
    assert meter.worst == (0.105, want)


def test_stall_meter_without_kernel_counters_says_other():
    clock = FakeClock()
    meter = StallMeter(clock=clock, read_steal=lambda: None, read_wait=lambda: None)
    meter.sample()
    clock.t += 200_000_000
    assert meter.explain(0.2) == "other" and meter.steal_s() is None


def test_stall_meter_reads_this_linux_host():
    meter = StallMeter()
    meter.sample()
    steal = meter.steal_s()
    assert steal is None or steal >= 0.0
    assert meter.explain(0.0) in ("steal", "runnable", "other")


def test_gc_pauses_times_each_collection_and_freeze_heap_freezes():
    pauses = GcPauses()
    try:
        gc.collect()
        got = pauses.as_dict()
        assert got["gc_collections"] >= 1 and got["gc_max_pause_ms"] >= 0.0
        assert pauses.total_ms >= pauses.max_ms > 0.0
    finally:
        pauses.close()
    n = pauses.count
    gc.collect()
    assert pauses.count == n  # unhooked
    try:
        freeze_heap()
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


def test_rt_share_reads_the_kernel_cap(tmp_path):
    (tmp_path / "sched_rt_runtime_us").write_text("950000\n")
    (tmp_path / "sched_rt_period_us").write_text("1000000\n")
    assert rt_share(str(tmp_path)) == pytest.approx(0.95)
    (tmp_path / "sched_rt_runtime_us").write_text("-1\n")
    assert rt_share(str(tmp_path)) is None  # not capped
    assert rt_share(str(tmp_path / "missing")) is None


def test_stall_meter_counts_steal_events_and_their_length():
    """The hypervisor takes CPU 0 for 100 ms (over three readings), later CPU 1 for 40 ms:
    two events, the longest 100 ms; steal below 30 ms between readings is none."""
    clock, kernel = FakeClock(), FakeKernel()
    meter = _meter(clock, kernel)
    for cpu, per_reading in ((0, (0.02, 0.05, 0.03, 0.0)), (1, (0.04, 0.0)), (0, (0.01,))):
        for lost in per_reading:
            kernel.steal[cpu] += lost
            clock.t += 50_000_000
            meter.sample()
    meter.sample()
    assert meter.steal_events == 2
    assert meter.longest_steal_s == pytest.approx(0.08)  # the readings at or over 30 ms
