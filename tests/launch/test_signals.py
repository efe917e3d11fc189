"""Signal plumbing: a stop flag set from a signal handler never deadlocks the loop waiting on
it (``threading.Event.set`` from a handler interrupting ``Event.wait`` did: two of 55 agents
ignored SIGTERM at a run's end)."""

import signal
import subprocess
import sys
import time

import pytest
from shoal.launch.signals import Interrupt, StopFlag

CHILD = """
import signal, sys
from shoal.launch.signals import {cls}
poke, term = {cls}(), {cls}()
signal.signal(signal.SIGUSR2, lambda *_: poke.set())
signal.signal(signal.SIGTERM, lambda *_: term.set())
print("ready", flush=True)
n = 0
while not term.is_set():
    if poke.wait(0.0002):
        n += 1
        poke = {cls}()
print(n, flush=True)
"""


@pytest.mark.system
def test_a_flag_set_by_thousands_of_signals_while_waited_on_never_deadlocks():
    p = subprocess.Popen([sys.executable, "-c", CHILD.format(cls="StopFlag")],
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        for _ in range(3000):  # each lands somewhere in the loop, often inside wait()
            p.send_signal(signal.SIGUSR2)
            time.sleep(0.0002)
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=20)
        assert p.returncode == 0 and int(out.strip()) > 0
    finally:
        if p.poll() is None:
            p.kill()


def test_stop_flag_and_interrupt_semantics():
    f = StopFlag()
    assert not f.is_set() and not f.wait(0.0)
    f.set()
    assert f.is_set() and f.wait(10.0)  # set: returns at once
    old = signal.getsignal(signal.SIGTERM)
    with Interrupt() as why:
        assert why() is None
        signal.raise_signal(signal.SIGTERM)
        assert why() == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is old
