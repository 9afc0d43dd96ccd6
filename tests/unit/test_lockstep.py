"""The plant's lockstep handshake and real-time ticker, without ROS."""

import numpy as np

from eha_msgs_py.receipt import WINDOW, RecorderTable
from eha_sim.nodes.lockstep import FORCE_HORIZON_NS, HELLO_S, MATCH_S, Lockstep
from eha_sim.nodes.realtime import GridStamps, Ticker

DT = 1_000_000  # ns


def lockstep(wait_for_load=True, discovery=3.5):
    return Lockstep(DT, wait_for_load, RecorderTable(10.0), discovery)


def test_a_tick_steps_only_with_its_voltage_and_the_load_announced():
    lock = lockstep()
    assert lock.missing() == [(0, "voltage"), (0, "load")] and not lock.may_step(0.0)
    assert not lock.voltage(5 * DT)  # an answer to another tick is not taken
    assert lock.voltage(0) and lock.missing() == [(0, "load")]
    assert lock.force(3 * DT, 100.0) == "taken"  # "100 N from tick 3 on" reaches tick 0
    assert lock.may_step(0.0)
    assert lock.force_at_tick(0.0) == 0.0  # not in force yet at tick 0
    lock.stepped()
    assert lock.tick == 1 and lock.missing() == [(0, "voltage")]  # each tick needs its answer
    for k in (1, 2, 3):
        lock.voltage(k * DT)
        assert lock.may_step(0.0)
        f = lock.force_at_tick(0.0)
        lock.stepped()
    assert f == 100.0 and lock.tick == 4
    assert lock.missing() == [(0, "voltage"), (0, "load")]  # the announcement reached tick 3 only


def test_hosted_actuators_share_the_tick_each_with_its_own_inputs():
    lock = Lockstep(DT, True, RecorderTable(10.0), 3.5, actuators=2)
    assert lock.voltage(0, 1) and lock.force(0, 5.0, 1) == "taken"
    assert lock.missing() == [(0, "voltage"), (0, "load")] and not lock.may_step(0.0)
    lock.voltage(0, 0)
    lock.force(2 * DT, -7.0, 0)  # actuator 0's load: -7 N from tick 2 on
    assert lock.may_step(0.0)
    assert lock.force_at_tick(0.0, 0) == 0.0 and lock.force_at_tick(0.0, 1) == 5.0
    lock.stepped()
    assert lock.missing() == [(0, "voltage"), (1, "voltage"), (1, "load")]
    lock.voltage(DT, 0)
    assert not lock.may_step(0.0)  # one actuator's answer does not step the other


def test_stale_and_far_ahead_forces_are_refused():
    lock = lockstep()
    lock.voltage(0)
    lock.force(0, 1.0)
    lock.stepped()
    assert lock.force(0, 2.0) == "stale"
    assert lock.force(DT + FORCE_HORIZON_NS + 1, 3.0) == "ahead"
    assert lock.inputs[0].force_until == 0


def test_recorders_hold_the_tick_back_and_the_hold_is_measured():
    lock = lockstep(wait_for_load=False)
    lock.recorders.receipt("/rec", 0)  # in the handshake, holds nothing yet
    assert lock.voltage(0) and not lock.may_step(0.0)
    assert lock.fresh_waited()  # it holds nothing: tick 0 is to be sent again
    lock.recorders.receipt("/rec", DT)  # it holds tick 0
    for k in range(WINDOW):  # WINDOW ticks may run ahead of what a recorder holds
        assert lock.voltage(k * DT) and lock.may_step(1.0), k
        lock.stepped()
    lock.voltage(WINDOW * DT)
    assert not lock.may_step(1.0) and lock.waiting_on == ["/rec"]
    assert not lock.may_step(1.5) and lock.holds == 2  # each hold once, however long
    assert not lock.fresh_waited()  # behind, not missing it: no resend
    lock.recorders.receipt("/rec", 2 * DT)
    assert lock.may_step(3.0) and lock.longest_hold == 2.0


def test_tick_0_waits_for_discovery_recorders_and_matching_within_bounds():
    lock = lockstep(discovery=3.5)
    assert not lock.may_start(3.0, 0, 0)
    assert lock.may_start(3.6, 0, 0) and not lock.left_out
    assert not lock.may_start(3.6, 1, 0) and not lock.may_start(3.6, 0, 2)
    assert lock.may_start(3.5 + MATCH_S, 0, 2) and not lock.left_out  # goes on unmatched
    assert not lock.may_start(3.5 + MATCH_S, 1, 2)  # a recorder gets longer to say so
    assert lock.may_start(3.5 + HELLO_S, 1, 0) and lock.left_out  # a recorder left out


class FakeClock:
    """Wall time that moves only when slept on (and by 1 us per reading, for the spin)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 1e-6
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


def test_the_ticker_keeps_the_period_counts_a_late_tick_and_skips_what_it_cannot_catch_up():
    clock = FakeClock()
    ticker = Ticker(1e-3, clock, clock.sleep)
    ticker.wait()
    start = clock.t
    for _ in range(50):
        ticker.wait()
    assert abs((clock.t - start) - 0.050) < 1e-4  # 50 periods of 1 ms
    clock.sleep(0.005)  # a stall of 5 periods: the next deadline is late
    ticker.wait()
    stats = ticker.stats()
    assert ticker.overruns == 1 and stats["overruns"] == 1 and 5.0 < stats["max_ms"] < 6.5
    assert 0.999 < stats["mean_ms"] < 1.2
    clock.sleep(0.05)  # hopelessly behind (50 periods): no burst of ticks to catch up
    assert 0.05 < ticker.wait() < 0.06  # how late after its deadline this tick is
    before = clock.t
    ticker.wait()
    assert clock.t - before > 0.9e-3 and ticker.overruns == 2
    periods = (clock.t - start) / 1e-3  # the missed deadlines skipped, the grid kept
    assert abs(periods - round(periods)) < 0.02 and round(periods) > 100


def test_the_ticker_is_late_while_many_recent_ticks_overran_not_for_ever():
    clock = FakeClock()
    ticker = Ticker(1e-3, clock, clock.sleep)
    for _ in range(20):  # 20 stalls of 3 periods in 200 ticks: late
        for _ in range(9):
            ticker.wait()
        clock.sleep(0.003)
        ticker.wait()
    assert ticker.late()
    for _ in range(1000):  # a second of good ticks: no longer late, the overruns stay counted
        ticker.wait()
    assert not ticker.late() and ticker.overruns == 20
    clock.sleep(0.003)  # one overrun now and then is not late
    ticker.wait()
    assert not ticker.late() and ticker.stats()["overruns"] == 21


def test_tick_stamps_stay_on_the_grid_and_follow_a_stepped_clock():
    """Readings of the node's clock within 0.2 ms of each deadline, some missing (a thread
    held between its two readings of the ticker's clock), one 0.5 s off alone: every stamp on
    the grid of the first reading. The clock stepped back 2 s, seen twice: the grid follows."""
    grid = GridStamps(1e-3)
    rng = np.random.default_rng(1)
    origin = 1_766_000_000_123_456_789  # a wall-clock epoch, ns
    index = np.cumsum(rng.integers(1, 4, 500))  # deadlines, some skipped
    noise = rng.integers(-100_000, 100_001, 500)
    readings = [origin + int(k) * DT + int(d) for k, d in zip(index, noise, strict=True)]
    for i in (3, 40, 41, 300):
        readings[i] = None
    readings[200] += 500_000_000
    stamps = [grid.stamp(int(k), r) for k, r in zip(index, readings, strict=True)]
    first = readings[0] - int(index[0]) * DT
    assert all(st == first + int(k) * DT and step == 0 for (st, step), k in zip(stamps, index, strict=True))
    k = int(index[-1])
    off = -2_000_000_000
    assert grid.stamp(k + 1, origin + (k + 1) * DT + off) == (first + (k + 1) * DT, 0)  # once: not yet
    stamp, step = grid.stamp(k + 2, origin + (k + 2) * DT + off + 50_000)
    assert step == off + 50_000 - (first - origin) and stamp == origin + (k + 2) * DT + off + 50_000
    assert grid.stamp(k + 3, None) == (stamp + DT, 0)


def test_the_ticker_counts_its_deadlines_on_their_grid():
    clock = FakeClock()
    ticker = Ticker(1e-3, clock, clock.sleep)
    for _ in range(5):
        ticker.wait()
    start = ticker.deadline - 5e-3
    clock.sleep(0.05)  # 50 deadlines missed: this tick is deadline 6, late; the next skips
    assert 0.048 < ticker.wait() < 0.05 and ticker.index == 6
    assert abs(ticker.deadline - (start + 6e-3)) < 1e-12
    ticker.wait()
    assert ticker.index == 6 + 49 + 1 and abs(ticker.deadline - (start + 56e-3)) < 1e-12
    assert 0 <= ticker.since_deadline() < 1e-4
