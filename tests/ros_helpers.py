"""Helpers for tests that run the EHA nodes in-process on their own rclpy context."""

from __future__ import annotations

import gc
import time
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from eha_msgs_py.node_main import make_executor


def overrides(**values) -> list[Parameter]:
    return [Parameter(k.replace("__", "."), value=v) for k, v in values.items()]


@contextmanager
def ros_context(domain_id: int | None = None, events: bool = False):
    """A context of its own (optionally on another DDS domain) and an executor for it. Every
    node made on the context is destroyed with it, in the executor or not: a node left alive
    keeps its DDS participant and its latched topics (a plant's ground truth of no faults),
    which a later test's recorder would then receive."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    ex = make_executor(ctx) if events else SingleThreadedExecutor(context=ctx)
    try:
        yield ctx, ex
    finally:
        # the executor's nodes first, with their threads (a recorder's): gc.get_objects() with
        # such a thread running broke it once (SystemError in _PyTuple_Resize, its bag unclosed)
        spun = ex.get_nodes()
        ex.shutdown()
        for node in spun:
            if _alive(node):
                _destroy(node)
        for node in live_nodes(ctx):  # then any made on the context and not spun
            _destroy(node)
        rclpy.try_shutdown(context=ctx)


def _destroy(node) -> None:
    try:
        node.destroy_node()
    except AttributeError:  # its constructor refused to start: the rcl node only
        Node.destroy_node(node)


def live_nodes(ctx: Context) -> list[Node]:
    """The nodes on `ctx` still in memory and not destroyed yet."""
    gc.collect()
    return [o for o in gc.get_objects() if isinstance(o, Node) and o.context is ctx and _alive(o)]


def _alive(node: Node) -> bool:
    try:
        with node.handle:
            return True
    except InvalidHandle:
        return False


def spin_for(ex, seconds: float, done=lambda: False) -> bool:
    """Spin for `seconds` or until done(); whether done() holds."""
    deadline = time.monotonic() + seconds
    while not done() and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    return done()


def spin_until(ex, done, timeout: float) -> None:
    """Spin until done() or the deadline; assert it was done."""
    assert spin_for(ex, timeout, done), "timed out"
