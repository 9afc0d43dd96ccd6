"""Ctrl-C and SIGTERM in the `eha` commands: kept where Python would swallow them, or turned
into an event where an exception must not be thrown."""

from __future__ import annotations

import _thread
import contextlib
import signal
import sys
import threading


@contextlib.contextmanager
def interruptible():
    """An event that Ctrl-C and SIGTERM set while the block runs (in the main thread), instead
    of raising KeyboardInterrupt inside the Dask client, whose state an exception thrown into
    it at any bytecode can leave unable to close."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    before = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def ctrl_c_kept():
    """Ctrl-C raises KeyboardInterrupt as by default, also where Python swallows it (in a
    ctypes callback, as numba loading its compiled code from the cache is): a helper thread
    sends it to the main thread again, to land a moment later once the callback has returned
    (in whatever handler is then in force), without its "Exception ignored" traceback. One
    still on its way when the block ends is raised once, as the block's. Where SIGINT is
    ignored (a background job) it stays ignored."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is not signal.default_int_handler or \
            threading.current_thread() is not threading.main_thread():
        yield
        return
    main_id, resent = threading.main_thread().ident, []  # resent: each helper's done event

    def resend(done: threading.Event) -> None:
        signal.pthread_kill(main_id, signal.SIGINT)
        done.set()

    def unraisable(info):
        if isinstance(info.exc_value, KeyboardInterrupt):
            resent.append(done := threading.Event())
            _thread.start_new_thread(resend, (done,))  # (a Thread's start() would wait here)
        else:
            hook(info)

    hook, sys.unraisablehook = sys.unraisablehook, unraisable
    pending = False
    try:
        try:
            yield
        finally:
            # SIGINT held while the helpers finish; one sent meanwhile is taken here and
            # raised once, as the block's
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            for done in resent:
                done.wait(1.0)
            pending = signal.sigtimedwait([signal.SIGINT], 0) is not None
    finally:
        sys.unraisablehook = hook
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if pending:
        raise KeyboardInterrupt
