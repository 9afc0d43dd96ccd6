"""ROS 2 node `eha_load`: the external force F_ex on /eha/external_force.

It follows the plant's time, whatever use_sim_time says. While a lockstep plant publishes
/clock, the profile is announced ahead of time: on each /clock = t it publishes, for every
plant tick up to t + lookahead, the ticks where the force changes and the last tick (so the
plant knows how far the announcement reaches), each message stamped with its tick and meaning
"F from this tick on". A step profile costs one message per /clock; the plant never waits for
it, and the force lands on the same tick in every run. With no /clock publisher in the graph
for WALL_AFTER_S (a real-time plant), it publishes at `rate` on the wall clock, the profile's
time counting from then.
"""

from __future__ import annotations

import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from eha_msgs_py import contract
from eha_msgs_py.diagnostics import OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import declare_section
from eha_msgs_py.silence import SilentInputs
from eha_sim.experiments.profiles import Profile, profile_texts
from eha_sim.model.params import node_section, texts
from eha_sim.model.rules import check_rules, number

# no /clock publisher discovered this long after the start: the wall clock (as the plant's
# discovery_time: Fast DDS announces every node again every 3 s, so all are known by then)
WALL_AFTER_S = 3.5
NEW_PLANT_S = 0.5  # wall clock: a newly matched plant gets no force this long (a lockstep one's
# /clock publisher may not be in the graph yet)
RULES = {"rate": (number(lambda x: 0 < x <= 1e5), "> 0 and <= 100000 Hz"),
         "lookahead": (number(lambda x: x > 0), "> 0 s")}


class LoadNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_load", **kwargs)
        section, notes = node_section("eha_load")
        profile_notes, profile_rules = profile_texts("profile", "N")
        self.values, self.unknown_parameters = declare_section(
            self, section, {**notes, **profile_notes}, {**texts(RULES), **profile_rules})
        self.profile = Profile.under(self.values, "profile")
        rate = check_rules(self.values, RULES)["rate"]
        self.period_ns = round(1e9 / rate)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub = contract.publisher(self, contract.EXTERNAL_FORCE)
        self._announced_ns: int | None = None  # lockstep: last tick announced
        self._announced_f = 0.0
        self._last_clock_ns = 0
        self.counts = {"published": 0, "clock": 0, "restarts": 0}
        self.force = self.profile(0.0)  # the last force sent (N)
        publish_status(self, self.status)
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        self._t0_ns: int | None = None  # wall clock: the profile's time 0
        self._start, self._rate = time.monotonic(), rate
        self.follows = "deciding"  # the time it follows: 'clock' (a lockstep plant's) or 'wall'
        self._wall_timer = None
        self._matched = 0  # subscribers of the force matched (wall clock: checked each period)
        self._held_until = 0.0  # monotonic s: no wall-clock force before, a new plant is matched
        self.silence = SilentInputs()
        self.silence.subscribe(self, contract.subscription, contract.CLOCK, self._on_clock)
        self.create_timer(0.5, self._decide, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"{self.profile.kind} force profile on {self._pub.topic_name}:"
            f" announced ahead on /clock (lockstep plant), else at {rate:g} Hz on the wall clock")

    def _on_set_parameters(self, params) -> SetParametersResult:
        candidate = {**self.values, **{p.name: p.value for p in params}}
        try:
            profile = Profile.under(candidate, "profile")
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if any(p.name in ("rate", "lookahead") for p in params):
            return SetParametersResult(successful=False,
                                       reason="rate and lookahead are fixed while the node runs")
        self.values, self.profile = candidate, profile
        return SetParametersResult(successful=True)

    def _publish(self, f: float, stamp) -> None:
        self._pub.publish(contract.force_message(f, stamp))
        self.force = f
        self.counts["published"] += 1

    def _decide(self) -> None:
        """Twice a second, and when a plant subscribes: a /clock publisher in the graph -> its
        time; none for WALL_AFTER_S since the start -> the wall clock, at `rate`."""
        if self.counts["clock"] or self.count_publishers(contract.CLOCK):
            self._follow_clock()
        elif self.follows == "deciding" and time.monotonic() - self._start > WALL_AFTER_S:
            self.follows, self._t0_ns = "wall", None
            self._wall_timer = self.create_timer(1.0 / self._rate, self._on_timer,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _follow_clock(self) -> None:
        self.follows = "clock"
        if self._wall_timer is not None:
            self.destroy_timer(self._wall_timer)
            self._wall_timer = None

    def status(self) -> Status:
        follows = self.follows
        values = {"profile": self.profile.kind, "force_N": f"{self.force:.1f}", "follows": follows,
                  "announced_until_s": "n/a" if self._announced_ns is None or follows != "clock"
                  else f"{self._announced_ns * 1e-9:.3f}",
                  "unknown_parameters": ",".join(self.unknown_parameters) or "none",
                  **{f"{k}_count": v for k, v in self.counts.items()}}
        silent = self.silence.silent()
        values["silent_inputs"] = "; ".join(silent) or "none"
        if silent:
            return WARN, "silent input: " + "; ".join(silent), values
        waiting = follows == "clock" and not self.counts["clock"]
        return OK, "waiting for /clock from the plant" if waiting else "running", values

    def _on_clock(self, msg) -> None:
        """Announce the force for the ticks up to /clock + lookahead (changes and the last)."""
        now = contract.time_ns(msg.clock)
        self.counts["clock"] += 1
        if self.follows != "clock":
            self._follow_clock()
        if self._announced_ns is not None and now <= self._last_clock_ns:
            # time went back (a plant restarted), or the plant sends its tick again: it waits,
            # perhaps for an announcement lost before it matched this node; announce anew
            self.counts["restarts"] += now < self._last_clock_ns
            self._announced_ns = None
        self._last_clock_ns = now
        horizon = now + round(self.values["lookahead"] * 1e9)
        j = now if self._announced_ns is None else self._announced_ns + self.period_ns
        first = self._announced_ns is None
        while j <= horizon:
            f = self.profile(j * 1e-9)
            if first or f != self._announced_f or j + self.period_ns > horizon:
                self._publish(f, contract.to_stamp(j * 1e-9))
                first = False
            self._announced_ns, self._announced_f = j, f
            j += self.period_ns

    def _on_timer(self) -> None:
        matched, wall_s = self._pub.get_subscription_count(), time.monotonic()
        if matched > self._matched:  # a new plant, perhaps a lockstep one: its /clock comes
            self._held_until = wall_s + NEW_PLANT_S  # into the graph a little after its match
        self._matched = matched
        if wall_s < self._held_until:
            return
        if self._held_until:  # the hold is over: a lockstep plant's /clock is in the graph now
            self._held_until = 0.0
            self._decide()
            if self.follows != "wall":
                return
        now = self._wall.now()
        if self._t0_ns is None:
            self._t0_ns = now.nanoseconds
        self._publish(self.profile((now.nanoseconds - self._t0_ns) * 1e-9), now.to_msg())


def main(args=None) -> int:
    return run_node(LoadNode, args)


if __name__ == "__main__":
    sys.exit(main())
