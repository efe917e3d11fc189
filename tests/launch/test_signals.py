"""Signal plumbing: a stop flag set from a signal handler never deadlocks the loop waiting on
it (``threading.Event.set`` from a handler interrupting ``Event.wait`` did: two of 55 agents
ignored SIGTERM at a run's end)."""

import signal
import subprocess
import sys
import time

import pytest

from shoal.proc.signals import Interrupt, StopFlag

CHILD = """
import signal, sys
from shoal.proc.signals import {cls}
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


LATE = """
import signal, sys, time
from shoal.launch import cli
from shoal.proc import signals
class Slow:  # module teardown that takes a while, as zenoh's does
    def __del__(self):
        print("teardown", flush=True)
        time.sleep(1.0)
keep = Slow()
if sys.argv[1] == "cli":
    sys.argv = ["shoal", "plan", sys.argv[2]]
    sys.exit(cli.main())
signals.stop_on_signals()  # a Python handler only: CPython resets it to SIG_DFL on exit
"""


@pytest.mark.parametrize("how, rc", [("handler", -signal.SIGTERM), ("cli", 0)])
def test_a_sigterm_while_the_interpreter_finalizes_does_not_kill_a_shoal_command(
        tmp_path, how, rc):
    """``shoal`` ignores SIGTERM once its command returned (signals.ignore_late_signals):
    the supervisor's SIGTERM to a process already exiting must not turn exit 0 into
    "killed by SIGTERM".  The ``handler`` case shows the hazard is real."""
    pos = tmp_path / "pos.json"
    pos.write_text('[{"id": 1, "x": 0.0, "y": 0.0}, {"id": 2, "x": 3.0, "y": 1.0}]')
    p = subprocess.Popen([sys.executable, "-c", LATE, how, str(pos)],
                         stdout=subprocess.PIPE, text=True)
    for line in p.stdout:
        if line.startswith("teardown"):
            time.sleep(0.2)
            p.send_signal(signal.SIGTERM)
            break
    p.stdout.read()
    assert p.wait(timeout=30) == rc


@pytest.mark.system
def test_zenohs_threads_block_sigterm_so_the_main_thread_gets_it():
    """Inside main_thread_only a session's threads inherit a mask that blocks SIGTERM and
    SIGINT (read from /proc: the property, not a race), and the main thread's is back."""
    code = r"""
import os, re, signal, threading
from shoal.proc.signals import main_thread_only
with main_thread_only():
    import zenoh
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    s = zenoh.open(c)
def blocked(task):
    text = open(f"/proc/self/task/{task}/status").read()
    mask = int(re.search(r"SigBlk:\s*([0-9a-f]+)", text).group(1), 16)
    return {sig for sig in (signal.SIGTERM, signal.SIGINT) if mask >> (sig - 1) & 1}
main = threading.get_native_id()
others = [t for t in os.listdir("/proc/self/task") if int(t) != main]
print(len(others), all(blocked(t) == {signal.SIGTERM, signal.SIGINT} for t in others),
      blocked(main) == set())
s.close()
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    n, others_blocked, main_free = r.stdout.split()
    assert int(n) > 0 and others_blocked == "True" and main_free == "True", r.stderr


def test_a_sigterm_that_a_zenoh_thread_took_still_sets_the_stop_flag():
    """The C handler writes to the wakeup pipe from any thread: a SIGTERM delivered to a
    thread other than the main one (pthread_kill) is seen by StopFlag.is_set at once."""
    code = r"""
import signal, threading, time
from shoal.proc.signals import stop_on_signals
flag = stop_on_signals()
done = threading.Event()
t = threading.Thread(target=done.wait)
t.start()
signal.pthread_kill(t.ident, signal.SIGTERM)   # delivered to that thread, not the main one
time.sleep(0.05)
print(flag.is_set())
done.set(); t.join()
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert r.stdout.split() == ["True"], r.stderr
