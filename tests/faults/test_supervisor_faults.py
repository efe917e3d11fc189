"""The supervisor's fault primitives on plain child processes: pause / resume (SIGSTOP /
SIGCONT of the group), kill with an expected death, restart as a new incarnation, and a
paused child still shut down cleanly."""

import sys
import time
from pathlib import Path

from shoal.launch.processes.supervisor import ProcSpec, Supervisor

SLEEPER = (sys.executable, "-c", "import time, signal, sys\n"
           "signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))\n"
           "print('up', flush=True)\nwhile True: time.sleep(0.05)")


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def _wait(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_pause_resume_kill_restart_and_shutdown(tmp_path):
    sup = Supervisor(tmp_path / "logs")
    try:
        a = sup.start(ProcSpec("agent-1", SLEEPER, required=False))
        b = sup.start(ProcSpec("agent-2", SLEEPER, required=False))
        assert _wait(lambda: "up" in a.out_path.read_text() and "up" in b.out_path.read_text())
        sup.pause(a)
        assert _wait(lambda: _state(a.pid) == "T")
        sup.resume(a)
        assert _wait(lambda: _state(a.pid) != "T")
        sup.kill(a, expected="fault kill")
        assert _wait(lambda: a.poll() is not None) and a.exit_code == -9
        a2 = sup.restart("agent-1")
        assert a2.incarnation == 1 and a2.pid != a.pid and sup.get("agent-1") is a2
        assert a2.out_path.name == "agent-1.1.out"
        assert _wait(lambda: "up" in a2.out_path.read_text())
        assert [c.name for c in sup.current()] == ["agent-2", "agent-1"]
        sup.pause(b)  # a stopped child must still end on shutdown (SIGCONT after SIGTERM)
        assert _wait(lambda: _state(b.pid) == "T")
    finally:
        sup.shutdown(timeout=5.0)
    rec = sup.records()
    assert rec[0]["exit_code"] == -9 and rec[0]["expected"] == "fault kill"
    assert rec[1]["exit_code"] == 0 and rec[1]["signals_sent"] == ["SIGSTOP", "SIGTERM",
                                                                   "SIGCONT"]
    assert rec[2]["exit_code"] == 0 and rec[2]["incarnation"] == 1 and "expected" not in rec[2]
