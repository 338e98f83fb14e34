"""Pacing and statistics of the sim loop, on a fake clock."""
import pytest
from sim_pkg.run_stats import Pacer, RunStats


class FakeClock:
    """A clock the test moves by hand."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _run(pacer, clock, frame_costs, poll=0.001):
    """Poll like the node's timer; return the wall times at which frames were made."""
    times = []
    for cost in frame_costs:
        while not pacer.due():
            clock.t += poll
        pacer.mark()
        times.append(clock.t)
        clock.t += cost
    return times


def test_pacer_keeps_the_average_rate_through_a_short_stall():
    clock = FakeClock()
    pacer = Pacer(1 / 30, clock=clock)
    costs = [0.005] * 10 + [0.06] + [0.005] * 49  # one frame overruns by almost a period
    times = _run(pacer, clock, costs)
    assert len(times) == 60
    assert times[-1] - times[0] == pytest.approx(59 / 30, abs=0.002)
    assert pacer.restarts == 0
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert min(gaps) >= 0.005 - 1e-9  # the catch-up frame follows at once, no faster


def test_pacer_never_runs_faster_than_its_period_on_average():
    clock = FakeClock()
    pacer = Pacer(0.1, clock=clock)
    times = _run(pacer, clock, [0.0] * 20)
    assert all(b - a == pytest.approx(0.1, abs=0.0011) for a, b in zip(times, times[1:]))


def test_pacer_restarts_instead_of_bursting_after_a_long_stall():
    clock = FakeClock()
    pacer = Pacer(0.1, clock=clock)
    times = _run(pacer, clock, [0.01, 1.0] + [0.01] * 10)
    assert pacer.restarts == 1
    after = times[2:]
    assert all(b - a >= 0.09 for a, b in zip(after, after[1:]))


def test_pacer_period_zero_is_always_due():
    pacer = Pacer(0.0, clock=FakeClock())
    assert all(pacer.due() for _ in range(5))


def test_run_stats_window_and_totals():
    clock = FakeClock()
    stats = RunStats(clock=clock)
    for k in range(1, 11):
        clock.t += 0.05
        stats.record(k / 30, 0.004, 0.001)
    s = stats.summary()
    assert s.frames_total == 10 and s.frames_in_window == 10
    assert s.fps == pytest.approx(20.0)
    assert s.render_ms_mean == pytest.approx(4.0) and s.publish_ms_mean == pytest.approx(1.0)
    assert s.real_time_factor == pytest.approx((10 / 30) / 0.5)
    clock.t += 1.0
    s2 = stats.summary()
    assert s2.frames_in_window == 0 and s2.frames_total == 10 and s2.real_time_factor == 0.0
