"""ROS 2 node `eha_load`: the external force F_ex on /eha/external_force.

With use_sim_time (the plant in lockstep) it answers /clock = t_k with the force of its
profile at the next tick t_(k+1), stamped t_(k+1) (and, on the first tick, the force at t_k
too): one tick ahead, so the plant rarely waits for it. The tick period is learnt from
consecutive /clock stamps (`rate` until then). Without use_sim_time it publishes at `rate` on
the wall clock, the profile's time counting from the node's start.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from eha_msgs_py import contract as c
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import declare_section, profile_from


class LoadNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_load", **kwargs)
        self.values = declare_section(self, "eha_load")
        self.profile = profile_from(self.values, "profile")
        rate = self.values["rate"]
        if not (isinstance(rate, (int, float)) and rate > 0):
            raise ValueError(f"rate={rate!r}: must be > 0 Hz")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub = self.create_publisher(c.TYPES[c.EXTERNAL_FORCE], c.EXTERNAL_FORCE, c.QOS)
        self.published = 0
        self._last_clock_ns: int | None = None
        if self.get_parameter("use_sim_time").value:
            self.create_subscription(Clock, c.CLOCK, self._on_clock, c.QOS)
        else:
            self._t0 = self.get_clock().now()
            self.create_timer(1.0 / rate, self._on_timer)

    def _on_set_parameters(self, params) -> SetParametersResult:
        candidate = {**self.values, **{p.name: p.value for p in params}}
        try:
            profile = profile_from(candidate, "profile")
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if any(p.name == "rate" for p in params):
            return SetParametersResult(successful=False, reason="rate is fixed while the node runs")
        self.values, self.profile = candidate, profile
        return SetParametersResult(successful=True)

    def _publish(self, t: float, stamp) -> None:
        self._pub.publish(c.force_message(self.profile(t), stamp))
        self.published += 1

    def _on_clock(self, msg: Clock) -> None:
        ns = c.stamp_ns(msg.clock)
        last, self._last_clock_ns = self._last_clock_ns, ns
        if last is None:
            self._publish(ns * 1e-9, msg.clock)
            period_ns = round(1e9 / self.values["rate"])
        elif ns > last:
            period_ns = ns - last
        else:
            return  # a repeated tick: its force has been sent
        nxt = ns + period_ns
        self._publish(nxt * 1e-9, c.to_stamp(nxt * 1e-9))

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        self._publish((now - self._t0).nanoseconds * 1e-9, now.to_msg())


def main(args=None) -> int:
    return run_node(LoadNode, args)


if __name__ == "__main__":
    sys.exit(main())
