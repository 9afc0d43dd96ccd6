"""The real-time plant's command watchdog without ROS (eha_sim/nodes/watchdog.py): the safe
state before the first command is no trip; every trip is counted, ERROR while it lasts and
WARN for SHOWN_S after, with its length and time; logged as it begins, repeats within
LOG_EVERY_S counted into the next line; every change of state on the tick (`check`), a
command only noting its time."""

import pytest

from eha_sim.nodes.watchdog import LOG_EVERY_S, SHOWN_S, Watchdog

TIMEOUT = 0.01


def test_before_the_first_command_the_plant_is_safe_and_no_trip_is_counted():
    w = Watchdog(TIMEOUT)
    assert w.active and w.check(100.0, 0.1) is None and w.trips == 0
    level, message, values = w.report(100.0)
    assert (level, message) == ("warn", "no voltage command yet: safe state (0 V, motor braked)")
    assert values["watchdog"] == "active" and values["watchdog_trips_count"] == "0"
    w.command(100.05)
    assert w.active  # until the tick takes it
    assert w.check(100.051, 0.151) is None and not w.active  # the first command: no log
    assert w.report(100.051)[0] is None


def test_a_short_trip_is_error_while_it_lasts_and_warn_for_shown_s_after():
    w = Watchdog(TIMEOUT)
    w.command(10.0)
    w.check(10.0, 1.0)
    assert w.check(10.0 + TIMEOUT, 1.0) is None and not w.active  # at the timeout: not yet
    said = w.check(10.02, 1.02)
    assert said == ("error", "no voltage command for 0.01 s at t=1.020 s: safe state (0 V, "
                             "motor braked) until commands return (1 trip(s) so far)")
    assert w.active and w.report(10.05)[:2] == ("error", "watchdog: no voltage command; safe "
                                                "state (0 V, motor braked)")
    assert w.report(10.05)[2]["watchdog_last_trip_s"] == "0.030"  # so far
    w.command(10.149)
    assert w.check(10.15, 1.15) is None and not w.active  # 0.13 s: a stall, not logged
    level, message, values = w.report(10.15 + SHOWN_S - 0.1)
    assert level == "warn" and message == ("watchdog tripped 1 time(s), the last for 0.130 s "
                                           "at t=1.020 s"), message
    assert (values["watchdog"], values["watchdog_last_trip_s"], values["watchdog_last_trip_at_s"],
            values["watchdog_trips_count"]) == ("ok", "0.130", "1.020", "1")
    assert w.report(10.16 + SHOWN_S)[0] is None  # shown for SHOWN_S, then running


def test_repeats_within_log_every_s_are_counted_into_the_next_line():
    w = Watchdog(TIMEOUT)
    w.command(0.0)
    w.check(0.0, 0.0)
    said = []
    for t in [1.0, 3.0, 5.0, 1.0 + LOG_EVERY_S + 0.5]:
        said.append(w.check(t, t))
        w.command(t + 0.1)
        w.check(t + 0.1, t + 0.1)
    assert said[0][1].endswith("(1 trip(s) so far)")
    assert said[1:3] == [None, None] and w.trips == 4
    assert said[3][1].endswith("(4 trip(s) so far, 2 more not logged since the last line)")


def test_an_outage_is_logged_when_commands_return():
    w = Watchdog(TIMEOUT)
    w.command(0.0)
    w.check(0.0, 0.0)
    w.check(0.5, 0.5)
    w.command(1.7)
    assert w.check(1.7, 1.7) == ("info", "commands back after 1.200 s: watchdog released")


def test_a_command_between_the_ticks_changes_nothing_until_the_next_tick():
    """The executor thread only notes the command's time: a trip beginning on the tick thread
    cannot be ended half-made, nor the safe state left by a command the tick has not seen."""
    w = Watchdog(TIMEOUT)
    w.command(0.0)
    w.check(0.0, 0.0)
    w.check(0.5, 0.5)  # tripped
    w.command(0.6)
    assert w.active and w.last.ended is None
    w.check(0.601, 0.601)
    assert not w.active and w.last.ended == 0.601


@pytest.mark.parametrize("now", [0.0, 1e6])
def test_timeout_0_is_no_watchdog(now):
    w = Watchdog(0.0)
    assert not w.active and w.check(now, 0.0) is None and w.report(now)[0] is None
