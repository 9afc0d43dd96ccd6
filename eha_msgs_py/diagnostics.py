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


def diagnostic_array(stamp, node_name: str, level: int, message: str,
                     values: dict[str, object]) -> DiagnosticArray:
    """One status named `<node>: status` with its values as strings."""
    st = DiagnosticStatus(level=level, name=f"{node_name}: status", message=message,
                          hardware_id=HARDWARE_ID,
                          values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [st]
    return arr


def publish_status(node, status: Callable[[], Status], stamp: Callable[[], object] | None = None):
    """Publish `status()` of `node` on /diagnostics every PERIOD_S of wall time (steady clock:
    it goes on while simulated time stands still, which is when it matters), stamped with
    `stamp()` or the node's clock. Returns the timer."""
    pub = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.QOS)

    def once() -> None:
        level, message, values = status()
        t = stamp() if stamp else node.get_clock().now().to_msg()
        pub.publish(diagnostic_array(t, node.get_name(), level, message, values))

    return node.create_timer(PERIOD_S, once, clock=Clock(clock_type=ClockType.STEADY_TIME))
