"""`main` of every EHA node: init with the command line's --ros-args, spin, clean shutdown."""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from eha_msgs_py.priority import own_process
from eha_sim.errors import EhaError

# a teardown that takes longer prints every thread's stack and exits 1
SHUTDOWN_LIMIT_S = float(os.environ.get("EHA_SHUTDOWN_LIMIT_S", 10.0))
# the node's own teardown done, rclpy's (the DDS participant's deletion) may take this long
DDS_TEARDOWN_S = 3.0
RCLPY_DIR = os.path.dirname(rclpy.__file__)


_stopping = {"asked": False}  # set by a Ctrl-C or SIGTERM


def _stop(signum, frame) -> None:
    """Ctrl-C or SIGTERM: the spin loop ends after the callback running now, the teardown is
    bounded, and a second signal ends the process at once. (Nothing is raised here: an
    exception thrown into a callback that the EventsExecutor runs can leave it unable to shut
    down.)"""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    faulthandler.dump_traceback_later(SHUTDOWN_LIMIT_S, exit=True)
    _stopping["asked"] = True


def make_executor(context=None):
    """rclpy's EventsExecutor (the lockstep loop across processes is faster with it: `eha
    bench` prints events_over_single_executor); EHA_EXECUTOR=single selects the
    SingleThreadedExecutor."""
    if os.environ.get("EHA_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def run_node(factory, args=None, until=None) -> int:
    """Create the node, spin until Ctrl-C or SIGTERM, then shut down cleanly.

    A node that cannot start (an EhaError: a bad parameter, a bag it cannot use) prints why
    and exits with status 2; any other exception there is a bug and shows its traceback.
    `until(node)` may end the node with an exit status (the player at the end of its bag);
    None keeps it running. The loop spins once at a time: the EventsExecutor's own spin()
    does not return on every error.
    Ctrl-C and SIGTERM take one path (`_stop`): the node stops after its current callback,
    and from the signal on the rest is bounded by SHUTDOWN_LIMIT_S up to the interpreter's
    exit: a node that hangs (a callback that never returns, DDS, destroy_node) prints every
    thread's stack on stderr and exits 1 instead of blocking a supervisor for ever.
    """
    own_process()
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop)
    try:
        node = factory()
    except EhaError as exc:
        print(f"cannot start: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = None
    failures: set[str] = set()
    code = 0
    try:
        # the start-up heap (modules, the compiled model) is left out of later collections: a
        # full collection over it stalls the process for tens of ms, tens of 1 kHz ticks
        gc.collect()
        gc.freeze()
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok() and not _stopping["asked"]:
            if until is not None and (done := until(node)) is not None:
                code = done
                break
            try:
                executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                raise
            except Exception as exc:  # a callback failed: report it, keep the node up
                if not rclpy.ok():
                    break  # a callback cut short by the shutdown
                kind = f"{type(exc).__name__}: {exc}"
                if kind not in failures:
                    failures.add(kind)
                    node.get_logger().error(f"callback failed (logged once per kind): {kind}")
    except ExternalShutdownException:
        pass
    finally:
        faulthandler.dump_traceback_later(SHUTDOWN_LIMIT_S, exit=True)
        threading.Thread(target=_guard_teardown, args=(threading.get_ident(), code),
                         daemon=True).start()
        if executor is not None:
            executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def _guard_teardown(main_id: int, code: int) -> None:
    """While the main thread tears down: stuck inside rclpy (the DDS participant's deletion,
    which Fast DDS now and then never finishes) for DDS_TEARDOWN_S after the node's own
    teardown, the process exits with its code and says so; stuck in the node's own code, the
    SHUTDOWN_LIMIT_S dump and exit 1 stay."""
    since = None
    while True:
        time.sleep(0.1)
        frame = sys._current_frames().get(main_id)
        if frame is None:
            return
        in_rclpy = frame.f_code.co_filename.startswith(RCLPY_DIR)
        since = (since or time.monotonic()) if in_rclpy else None
        if since is not None and time.monotonic() - since > DDS_TEARDOWN_S:
            where = traceback.format_stack(frame)[-1].strip().replace("\n", ": ")
            print(f"[WARN] the DDS teardown did not end within {DDS_TEARDOWN_S} s ({where}); "
                  f"the node's own was done: exiting with {code}", file=sys.stderr, flush=True)
            sys.stdout.flush()
            os._exit(code)
