"""/diagnostics messages of the EHA nodes (diagnostic_msgs/DiagnosticArray, about 1 Hz)."""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from eha_msgs_py import contract

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
HARDWARE_ID = "eha"
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", DiagnosticStatus.STALE: "STALE"}
PERIOD_S = 1.0
Status = tuple[int, str, dict[str, object]]  # level, message, values


def status_name(node, actuator: str = "") -> str:
    """`<namespace>/<node>: status` without the leading slash (`eha_plant: status`,
    `left/eha_plant: status`); an actuator hosted by a plant node is named as if its node ran
    in the actuator's namespace."""
    ns = "/".join(p for p in (node.get_namespace().strip("/"), actuator) if p)
    return f"{ns + '/' if ns else ''}{node.get_name()}: status"


def diagnostic_array(stamp, statuses: dict[str, Status]) -> DiagnosticArray:
    """The statuses by name, with their values as strings."""
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [DiagnosticStatus(level=level, name=name, message=message, hardware_id=HARDWARE_ID,
                                   values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
                  for name, (level, message, values) in statuses.items()]
    return arr


def publish_status(node, status: Callable[[], Status], stamp: Callable[[], object] | None = None):
    """Publish `status()` of `node` on /diagnostics every PERIOD_S of wall time (steady clock:
    it goes on while simulated time stands still, which is when it matters), stamped with
    `stamp()` or the node's clock. Returns the timer."""
    name = status_name(node)
    return publish_statuses(node, lambda: {name: status()}, stamp)


def publish_statuses(node, statuses: Callable[[], dict[str, Status]],
                     stamp: Callable[[], object] | None = None):
    """publish_status for a node with several statuses (by name)."""
    pub = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.QOS)

    def once() -> None:
        t = stamp() if stamp else node.get_clock().now().to_msg()
        pub.publish(diagnostic_array(t, statuses()))

    return node.create_timer(PERIOD_S, once, clock=Clock(clock_type=ClockType.STEADY_TIME))
