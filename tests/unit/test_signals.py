"""Ctrl-C in the `eha` commands (eha_sim/tools/signals.py)."""

import pytest


def test_a_ctrl_c_swallowed_in_a_ctypes_callback_ends_the_block_once_it_returns(monkeypatch):
    """Python drops an exception raised in a ctypes callback ("Exception ignored on calling
    ctypes callback function"); numba loads its cached code through one, so a Ctrl-C that
    lands there is lost by default. Within ctrl_c_kept (around every `eha` command) it lands
    a moment after the callback: the rest of the block does not run."""
    import ctypes
    import os
    import signal
    import sys
    import time

    from eha_sim.tools.signals import ctrl_c_kept

    @ctypes.CFUNCTYPE(None)
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs between these bytecodes
            pass

    printed = []  # what Python would print as "Exception ignored ..."
    monkeypatch.setattr(sys, "unraisablehook", lambda info: printed.append(info.exc_type))
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal
    try:
        callback()  # outside: the default handler's KeyboardInterrupt is swallowed
        assert printed == [KeyboardInterrupt]
        after = []
        with pytest.raises(KeyboardInterrupt), ctrl_c_kept():
            callback()
            time.sleep(2.0)  # Ctrl-C delivered again, a moment later, ends it
            after.append("ran on")
        assert after == []
        assert printed == [KeyboardInterrupt]  # not printed again
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_ctrl_c_swallowed_at_the_end_of_the_block_is_raised_once(monkeypatch):
    """The block ends right after the callback: the Ctrl-C sent again is raised once, as the
    block's, and nothing is left pending after it."""
    import ctypes
    import os
    import signal
    import sys
    import time

    from eha_sim.tools.signals import ctrl_c_kept

    @ctypes.CFUNCTYPE(None)
    def callback():
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass

    monkeypatch.setattr(sys, "unraisablehook", lambda info: None)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for _ in range(20):
            with pytest.raises(KeyboardInterrupt), ctrl_c_kept():
                callback()
            time.sleep(0.05)  # a second one would land here
            assert signal.SIGINT not in signal.sigpending()
    finally:
        signal.signal(signal.SIGINT, before)
