"""Helpers for tests that run the EHA nodes in-process on their own rclpy context."""

from __future__ import annotations

import time
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter


def overrides(**values) -> list[Parameter]:
    return [Parameter(k.replace("__", "."), value=v) for k, v in values.items()]


@contextmanager
def ros_context():
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    try:
        yield ctx, ex
    finally:
        ex.shutdown()
        for node in list(ex.get_nodes()):
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def spin_until(ex, done, timeout: float) -> None:
    """Spin until done() or the deadline; assert it was done."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    assert done(), "timed out"
