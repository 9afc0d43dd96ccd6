"""/diagnostics messages of the EHA nodes (diagnostic_msgs/DiagnosticArray, about 1 Hz)."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
HARDWARE_ID = "eha"
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", DiagnosticStatus.STALE: "STALE"}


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
