"""The controller's judgement of state stamps: stray messages are dropped, restarts are new runs."""

from eha_controller.timeline import JUMP_NS, STALE_NS, Timeline, stale

MS = 1_000_000


def run(stamps):
    tl = Timeline()
    return [tl.judge(ns) for ns in stamps]


def test_a_plant_s_ticks_are_acted_on_and_a_tick_sent_again_is_a_repeat():
    assert run([0, MS, 2 * MS, 2 * MS, 5 * MS]) == ["new", "next", "next", "repeat", "next"]


def test_a_stray_state_back_in_time_is_dropped_and_the_loop_goes_on():
    # `ros2 topic pub` with stamp 0 in the middle of a run
    assert run([2500 * MS, 0, 2501 * MS]) == ["new", "held", "next"]


def test_a_stray_state_far_ahead_does_not_make_the_real_ones_look_like_a_restart():
    # a state stamped sec: 99999
    stray = 99999 * 1000 * MS
    assert run([2500 * MS, stray, 2501 * MS, 2502 * MS]) == ["new", "held", "next", "next"]


def test_a_restarted_plant_is_a_new_run_once_its_tick_comes_again_or_goes_on():
    # lockstep: tick 0 of the new plant, unanswered, sent again
    assert run([4000 * MS, 0, 0, MS]) == ["new", "held", "new", "next"]
    # real time: the new plant's ticks go on from its start
    t = 9000 * MS
    assert run([t, 100 * MS, 101 * MS, 102 * MS]) == ["new", "held", "new", "next"]


def test_a_plant_back_after_a_long_stall_is_a_new_run_a_short_one_is_not():
    assert run([0, JUMP_NS, 2 * JUMP_NS + MS, 2 * JUMP_NS + 2 * MS]) == ["new", "next", "held", "new"]


def test_a_real_time_state_that_arrives_late_is_stale_a_simulated_one_never():
    """A backlog after a controller's stall (states 130 ms old on the wall clock) is not acted
    on; the newest, a fraction of a tick old, is; lockstep's simulated stamps (from 0) are
    never stale, however far from the wall clock."""
    now = 1_767_225_600 * 10**9  # a wall clock
    assert stale(now - 130 * MS, now) and stale(now - STALE_NS - 1, now)
    assert not stale(now - MS // 3, now) and not stale(now - STALE_NS, now)
    assert not stale(5 * MS, now) and not stale(0, now)  # simulated time
    assert not stale(now + MS, now)  # a clock a little ahead of this one
