"""ROS 2 node `eha_bag_recorder`: records topics into a rosbag2 bag (MCAP or sqlite3).

Subscribes to the chosen topics (default: every topic of the contract) and writes the
serialized messages as they arrive, without deserializing them. A message's timestamp is its
header stamp (or, for /clock, its time): in lockstep that is the simulated tick. Unstamped
messages (Float64) get their time of arrival on the node's clock, as `ros2 bag record` files
every message: with use_sim_time the last /clock, which the plant sends every clock_divider
ticks. Ctrl-C or SIGTERM closes the bag.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from eha_msgs_py import contract as c
from eha_msgs_py.diagnostics import ERROR, OK, WARN, Status, publish_status
from eha_msgs_py.node_main import run_node
from eha_msgs_py.node_params import check_rules, declare_section, is_bool, refuse_changes, strings

from .bag import STAMPED, STORAGES, BagWriter, stamp_ns

SYNC_PERIOD_S = 1.0
# A plant state stamped this far from the wall clock carries simulated time
SIM_TIME_GAP_NS = 3600 * 10**9
RULES = {
    "output": (lambda x: isinstance(x, str), "a folder name (\"\" = eha_<date>_<time>)"),
    "storage": (lambda x: x in STORAGES, f"one of {sorted(STORAGES)}"),
    "compress": (is_bool, "true or false"),
    "topics": (strings(lambda t: t in c.TYPES), f"topics of the contract: {sorted(c.TYPES)}"),
}


def msgtype_name(cls) -> str:
    """`pkg/msg/Name` of a generated message class."""
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class RecorderNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("eha_bag_recorder", **kwargs)
        values = check_rules(declare_section(self, "eha_bag_recorder"), RULES)
        topics = list(values["topics"]) or list(c.TYPES)
        out = values["output"] or f"eha_{time.strftime('%Y%m%d_%H%M%S')}"
        self.writer = BagWriter(Path(out), values["storage"], values["compress"])
        self.get_logger().info(f"recording {topics} into {self.writer.path} ({values['storage']})")
        for topic in topics:
            cls = c.TYPES[topic]
            name = msgtype_name(cls)
            self.writer.add_topic(topic, name)
            stamped = name in STAMPED
            self.create_subscription(cls, topic, lambda data, t=topic, s=stamped: self._on(t, s, data),
                                     c.QOS_KEEP, raw=True)
        self.failed, self.lost = "", 0  # why recording stopped; messages not written
        # whether the plant's stamps and this node's clock agree (checked on the first state)
        self.sim_time = self.get_parameter("use_sim_time").value
        self.clock_check = "not yet"
        publish_status(self, self.status)
        self.create_timer(SYNC_PERIOD_S, self._sync, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        refuse_changes(self)

    def _on(self, topic: str, stamped: bool, data: bytes) -> None:
        if self.failed:
            self.lost += 1
            return
        t_ns = stamp_ns(data) if stamped else self.get_clock().now().nanoseconds
        if topic == c.JOINT_STATES and self.clock_check == "not yet":
            self._check_stamp(t_ns)
        try:
            self.writer.write(topic, t_ns, data)
        except OSError as exc:
            self.lost += 1
            self._fail(exc)

    def _check_stamp(self, t_ns: int) -> None:
        """Unstamped topics get this node's clock: warn once if the plant's stamps are on
        another (simulated time on a wall-clock recorder, or the other way round)."""
        wall_stamps = abs(time.time_ns() - t_ns) < SIM_TIME_GAP_NS
        if wall_stamps and self.sim_time:
            self.clock_check = ("the plant's stamps are wall-clock times, this recorder runs on "
                                "simulated time: start it without use_sim_time")
        elif not wall_stamps and not self.sim_time:
            self.clock_check = ("the plant's stamps are far from this recorder's wall clock "
                                "(simulated time?): start it with use_sim_time:=true")
        else:
            self.clock_check = "ok"
            return
        self.get_logger().warning(f"{self.clock_check}; unstamped topics (motor current, "
                                  "position commands) are filed on this recorder's clock")

    def _fail(self, exc: OSError) -> None:
        """A write failed (a full disk, a file size limit, a vanished drive): stop recording
        and leave the file as it is, every complete chunk in it; the node stays up."""
        self.failed = str(exc)
        self.writer.abort()
        self.get_logger().error(
            f"cannot write to {self.writer.path}: {exc}; recording stopped, the bag keeps its "
            f"complete chunks (eha recover {self.writer.path})")

    def _sync(self) -> None:
        """Once a second: what is written goes from the OS to the disk (a power loss then
        costs at most the last second and the chunk being filled)."""
        if self.failed:
            return
        try:
            self.writer.sync()
        except OSError as exc:
            self._fail(exc)

    def status(self) -> Status:
        if self.failed:
            level, message = ERROR, f"recording stopped: {self.failed}"
        elif self.clock_check not in ("ok", "not yet"):
            level, message = WARN, f"recording; {self.clock_check}"
        else:
            level, message = OK, "recording"
        mcap = list(self.writer.path.glob("*.mcap"))
        return level, message, {
            "output": str(self.writer.path), "written_count": sum(self.writer.counts.values()),
            "lost_count": self.lost, "topics": len(self.writer.counts),
            "clock_check": self.clock_check,
            "bytes_on_disk": sum(f.stat().st_size for f in mcap) if mcap else "n/a (sqlite3)"}

    def destroy_node(self) -> None:
        if not self.failed:
            try:
                self.writer.close()
                self.get_logger().info(f"bag closed: {self.writer.path} {self.writer.counts}")
            except OSError as exc:
                self._fail(exc)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
