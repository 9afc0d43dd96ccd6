"""SilentInputs: an input with a publisher (matched, or in the graph only) and silent is said
after SILENT_S, with its topic, how long and from how many publishers; a message, or no
publisher, ends it."""

from eha_msgs_py.silence import SILENT_S, SilentInputs


class FakeSubscription:
    def __init__(self, topic: str) -> None:
        self.topic_name, self.publishers, self.callback = topic, 0, None

    def get_publisher_count(self) -> int:  # matched to this subscription
        return self.publishers


class FakeNode:
    def __init__(self) -> None:
        self.graph: dict[str, int] = {}

    def count_publishers(self, topic: str) -> int:  # in the graph, matched or not
        return self.graph.get(topic, 0)


def watched():
    now = [0.0]
    got = []
    watch = SilentInputs(clock=lambda: now[0])

    def create(node, topic, callback, **kwargs):
        sub = FakeSubscription(topic)
        sub.callback = callback
        return sub

    node = FakeNode()
    sub = watch.subscribe(node, create, "/eha/joint_states", got.append)
    return watch, sub, now, got, node


def test_silence_is_counted_from_the_match_and_said_after_silent_s():
    watch, sub, now, got, node = watched()
    now[0] = 100.0
    assert watch.silent() == []  # no publisher: nothing expected
    sub.publishers = 1
    assert watch.silent() == []  # matched now: the count starts
    now[0] = 100.0 + SILENT_S - 0.1
    assert watch.silent() == []
    now[0] = 100.0 + SILENT_S + 2.0
    assert watch.silent() == ["/eha/joint_states: nothing for 7 s from 1 publisher(s)"]


def test_a_message_or_the_publisher_gone_ends_the_silence():
    watch, sub, now, got, node = watched()
    sub.publishers = 2
    watch.silent()
    now[0] = SILENT_S + 1.0
    assert len(watch.silent()) == 1
    sub.callback("state")  # heard: passed on, and the silence counts from it
    assert got == ["state"] and watch.silent() == []
    now[0] += SILENT_S - 0.5
    assert watch.silent() == []
    now[0] += 1.0
    assert "from 2 publisher(s)" in watch.silent()[0]
    sub.publishers = 0  # the publisher went away: nothing to expect
    assert watch.silent() == []
    sub.publishers = 1  # a new one: counted from its match, not from the last message
    assert watch.silent() == []
    now[0] += SILENT_S
    assert watch.silent() == ["/eha/joint_states: nothing for 5 s from 1 publisher(s)"]


def test_a_publisher_in_the_graph_but_not_matched_counts():
    """Of incompatible QoS, or seen by discovery while its data never comes: silent too."""
    watch, sub, now, got, node = watched()
    node.graph["/eha/joint_states"] = 3
    watch.silent()
    now[0] += SILENT_S
    assert watch.silent() == ["/eha/joint_states: nothing for 5 s from 3 publisher(s)"]
