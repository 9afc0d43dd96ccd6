"""The recording handshake's pure state: what a recorder says it holds, whom the plant waits
for, and what a reader counts from sequence numbers."""

import time

from eha_msgs_py.receipt import GONE_NS, WINDOW, Receipt, RecorderTable, Sequence

MS = 1_000_000


def test_a_recorder_holds_the_tick_all_its_topics_have():
    r = Receipt(["/js", "/v"])
    assert r.holds_before() == 0  # nothing yet
    r.hold("/js", 0)
    assert r.holds_before() == 0  # the command of tick 0 has not come
    r.hold("/v", 0)
    r.hold("/js", 5 * MS)
    assert r.holds_before() == 1  # tick 0 held, tick 1 not (on /v)
    assert Receipt([]).holds_before() == GONE_NS  # no tick topic: nobody waits for it


def test_a_repeat_is_the_same_bytes_with_the_same_stamp():
    r = Receipt(["/js"])
    assert not r.is_repeat("/js", 0, b"a")
    assert r.is_repeat("/js", 0, b"a")  # sent again
    assert not r.is_repeat("/js", 0, b"b")  # same stamp, other content: a new run
    assert not r.is_repeat("/v", 0, b"a")  # other topic
    assert r.repeats == {"/js": 1}


def test_the_plant_waits_for_a_recorder_window_ticks_behind():
    t = RecorderTable(timeout_s=10.0)
    assert t.waiting_for(1, MS) == []  # no recorder: no wait
    t.receipt("/rec", 0)
    assert t.waiting_for(1, MS) == ["/rec"] and t.fresh() == ["/rec"]  # tick 1 needs tick 0
    t.receipt("/rec", 1)  # holds tick 0
    assert t.waiting_for(WINDOW, MS) == []
    assert t.waiting_for(WINDOW + 1, MS) == ["/rec"]  # tick WINDOW + 1 needs tick 1
    t.receipt("/rec", 0)  # a late, older receipt changes nothing
    assert t.waiting_for(WINDOW, MS) == []
    t.receipt("/rec", GONE_NS)  # left
    assert t.waiting_for(10**6, MS) == []


def test_a_silent_recorder_is_dropped_and_remembered():
    t = RecorderTable(timeout_s=0.05)
    t.receipt("/a", 1)
    t.receipt("/b", 1)
    assert t.drop_silent(["/a"], 7 * MS) == []
    time.sleep(0.06)
    assert t.drop_silent(["/a"], 7 * MS) == ["/a"]  # only those waited for
    assert t.waiting_for(10**6, MS) == ["/b"] and t.dropped == {"/a": 7 * MS}
    t.receipt("/a", 2)  # back: waited for again, its gap still on record
    assert "/a" in t.holds and t.dropped == {"/a": 7 * MS}


def test_a_recorder_that_repeats_what_it_holds_is_dropped_too():
    """Receipts that never hold more (a recorder whose intake is stuck) do not keep the plant
    waiting for ever; one that moves on is not dropped however slowly."""
    t = RecorderTable(timeout_s=0.05)
    t.receipt("/stuck", 5 * MS)
    t.receipt("/slow", 5 * MS)
    for k in range(4):
        time.sleep(0.02)
        t.receipt("/stuck", 5 * MS)
        t.receipt("/slow", (6 + k) * MS)
    assert t.drop_silent(["/stuck", "/slow"], 9 * MS) == ["/stuck"]


def test_sequence_numbers_count_what_was_missed():
    s = Sequence()
    assert s.see(4, 40) == 0 and s.joined_after == 3  # 1..3 before this reader matched
    assert s.see(5, 50) == 0
    assert s.see(9, 90) == 3 and s.lost == 3 and s.gaps == [(3, 50, 90)]
    assert s.see(1, 10) == 0 and s.restarts == 1 and s.lost == 3  # a publisher started anew
    assert s.see(None, 0) == 0  # no numbers from the middleware


def test_ticks_after_the_last_seen_up_to_the_plant_s_last_are_missed_at_the_end():
    s = Sequence()
    assert s.unrepaired(4 * MS, MS) == 0  # nothing seen: nothing to count from
    s.see(1, 0)
    s.see(2, MS)
    assert s.unrepaired(None, MS) == 0 and s.unrepaired(MS, MS) == 0  # the end not known, or seen
    assert s.unrepaired(4 * MS, MS) == 3  # ticks 2, 3 and 4 never came
    assert s.unrepaired(4 * MS, None) == 0  # no tick period known yet
    assert s.unrepaired(4 * MS, MS, lambda ns: ns >= 3 * MS) == 1  # 3 and 4 not sent: a dropout
