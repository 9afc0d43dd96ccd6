"""Helpers for tests that run the EHA nodes in-process on their own rclpy context."""

from __future__ import annotations

import time
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from eha_msgs_py.node_main import make_executor


def overrides(**values) -> list[Parameter]:
    return [Parameter(k.replace("__", "."), value=v) for k, v in values.items()]


@contextmanager
def ros_context(domain_id: int | None = None, events: bool = False):
    """A context of its own (optionally on another DDS domain) and an executor for it."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    ex = make_executor(ctx) if events else SingleThreadedExecutor(context=ctx)
    try:
        yield ctx, ex
    finally:
        nodes = list(ex.get_nodes())  # before shutdown, which forgets them
        ex.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def spin_for(ex, seconds: float, done=lambda: False) -> bool:
    """Spin for `seconds` or until done(); whether done() holds."""
    deadline = time.monotonic() + seconds
    while not done() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    return done()


def spin_until(ex, done, timeout: float) -> None:
    """Spin until done() or the deadline; assert it was done."""
    assert spin_for(ex, timeout, done), "timed out"
