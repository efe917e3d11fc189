"""Signal plumbing shared by every ``shoal`` process (router, world, agent, launcher tools).

:class:`StopFlag` is what SIGTERM / SIGINT set.  It is a plain attribute, not a
``threading.Event``: a Python signal handler runs on the main thread between bytecodes, and
``Event.set()`` called from it while the main thread is inside ``Event.wait()`` tries to take
the lock that ``wait`` holds - the process deadlocks and ignores every later SIGTERM (seen:
2 of 55 agents SIGKILLed at a run's end; their stack dumps showed ``set`` inside ``wait``).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time
from contextlib import contextmanager

from shoal import exitcodes


class StopFlag:
    """Set once by a signal (or by :meth:`set` from any thread); polled by the main loops.

    With a wakeup pipe (:func:`stop_on_signals`) :meth:`is_set` also reads it: CPython's C
    handler writes the signal's number there from whichever thread the kernel picked, while
    the Python handler waits for the main thread to notice - which it did not, twice, in a
    queue's timed wait (an agent ignored SIGTERM for 10 s and was SIGKILLed)."""

    def __init__(self, wakeup: int | None = None, sigs=()) -> None:
        self._set = False
        self._wakeup, self._sigs = wakeup, {int(x) for x in sigs}

    def set(self, *_: object) -> None:
        self._set = True

    def is_set(self) -> bool:
        if not self._set and self._wakeup is not None:
            try:
                got = os.read(self._wakeup, 512)
            except BlockingIOError:
                got = b""
            if self._sigs & set(got):
                self._set = True
        return self._set

    def wait(self, seconds: float) -> bool:
        """Sleep ``seconds`` (a signal's handler runs meanwhile); returns :meth:`is_set`."""
        if not self.is_set():
            time.sleep(seconds)
        return self.is_set()


def stop_on_signals(sigs=(signal.SIGTERM, signal.SIGINT)) -> StopFlag:
    """A :class:`StopFlag` that ``sigs`` set (call from the main thread)."""
    r, w = os.pipe()
    os.set_blocking(r, False)
    os.set_blocking(w, False)
    flag = StopFlag(r, sigs)
    for sig in sigs:
        signal.signal(sig, flag.set)
    signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    return flag


@contextmanager
def main_thread_only(sigs=(signal.SIGTERM, signal.SIGINT)):
    """Threads started inside (zenoh's runtime, its callbacks) block ``sigs``, so the kernel
    delivers them to the main thread.  A process-directed signal may otherwise land on any
    thread; landing on one of zenoh's, it left the main thread blocked in a queue's timed
    wait never told (CPython checks for a signal where it arrived): an agent ignored its
    SIGTERM for 10 s and was SIGKILLed at the end of a run.  The main thread's own mask is
    restored on exit (a signal that came meanwhile is delivered then)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def exit_on_term() -> None:
    """Until the process installs its own handler, SIGTERM is a clean ``exit 0``."""
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(exitcodes.OK))


def ignore_late_signals() -> None:
    """The process is exiting: SIGTERM and SIGINT are ignored from here on.

    CPython restores ``SIG_DFL`` for every signal with a Python handler while it finalizes,
    *before* it tears down modules and the threads of extension libraries (zenoh's take
    a while).  A supervisor's SIGTERM that lands then kills a process that had already
    finished cleanly (seen: the world, stopped by ``Ctl(stop)``, reported "killed by
    SIGTERM" after writing world.json).  ``SIG_IGN`` survives finalization; a process that
    hangs there is still ended by the supervisor's SIGKILL."""
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, signal.SIG_IGN)


def stacks_on_usr1() -> None:
    """SIGUSR1 writes every thread's Python stack to stderr (the supervisor asks for it
    before it SIGKILLs a child that did not stop: the log then says where it hung)."""
    faulthandler.register(signal.SIGUSR1, all_threads=True)


class Interrupt:
    """``with Interrupt() as why:`` - SIGINT / SIGTERM record their name instead of killing
    (the launcher and the in-process runner then stop everything and still write their
    outputs); ``why()`` is that name, or None.  The previous handlers come back on exit."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict = {}

    def __enter__(self) -> Interrupt:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.signal = signal.Signals(signum).name

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def __call__(self) -> str | None:
        return self.signal
