"""The supervisor leaves no process behind and reports every exit code."""

import sys
import time

import pytest

from shoal.launch.processes.supervisor import ProcSpec, Supervisor, SupervisorError

PY = sys.executable
# a child that starts a grandchild (same process group) and then sleeps
PARENT = ("import subprocess, sys, time; "
          "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
          "print('ready', flush=True); time.sleep(60)")
STUBBORN = ("import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
            "print('ready', flush=True); time.sleep(60)")


def test_shutdown_kills_children_and_grandchildren(tmp_path, procscan):
    sup = Supervisor(tmp_path)
    a = sup.start(ProcSpec("a", (PY, "-c", PARENT)))
    b = sup.start(ProcSpec("b", (PY, "-c", STUBBORN)))
    sup.wait_for_line(a, "ready", 20)
    sup.wait_for_line(b, "ready", 20)
    deadline = time.monotonic() + 10
    while len(procscan.in_session(a.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    group_a = procscan.in_session(a.pid)
    assert len(group_a) == 2  # the child and its grandchild, in the child's own session
    t0 = time.monotonic()
    sup.shutdown(order=[["a"], ["b"]], timeout=1.0)
    assert time.monotonic() - t0 < 10
    assert procscan.in_session(a.pid) == [] and procscan.in_session(b.pid) == []
    assert not any(procscan.alive(p) for p in group_a + [b.pid])
    rec = {r["name"]: r for r in sup.records()}
    assert rec["a"]["exit_code"] == -15 and rec["a"]["killed_by"] == "SIGTERM"
    assert rec["b"]["exit_code"] == -9 and rec["b"]["signals_sent"] == ["SIGTERM", "SIGKILL"]


def test_exit_codes_and_logs(tmp_path):
    sup = Supervisor(tmp_path)
    c = sup.start(ProcSpec("x", (PY, "-c", "import sys; print('out'); "
                                          "print('bad thing', file=sys.stderr); sys.exit(3)")))
    c.popen.wait(20)
    assert [x.name for x in sup.poll_exited()] == ["x"]
    assert c.exit_code == 3 and sup.records()[0]["exit_code"] == 3
    assert (tmp_path / "x.out").read_text() == "out\n"
    assert c.tail() == "bad thing"


def test_readiness_errors_name_the_process(tmp_path):
    sup = Supervisor(tmp_path)
    dead = sup.start(ProcSpec("early", (PY, "-c", "import sys; print('oops', file=sys.stderr); sys.exit(4)")))
    with pytest.raises(SupervisorError, match=r"early exited before it was ready \(exit code 4\): oops"):
        sup.wait_for_line(dead, "ready", 20)
    slow = sup.start(ProcSpec("slow", (PY, "-c", "import time; time.sleep(30)")))
    with pytest.raises(SupervisorError, match="slow did not print 'ready' within 0.3 s"):
        sup.wait_for_line(slow, "ready", 0.3)
    sup.shutdown(timeout=2.0)
    assert slow.exit_code is not None


def hung_at_shutdown():
    """Stand-in for a shoal subcommand stuck at shutdown: SIGTERM ignored, blocked in a
    named function (the stack dump must name it)."""
    import signal

    from shoal.proc import signals

    signals.stacks_on_usr1()
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("ready", flush=True)
    time.sleep(60)


def test_a_child_stuck_at_shutdown_leaves_its_stacks_in_its_log(tmp_path):
    here = str(__import__("pathlib").Path(__file__).parent)
    code = f"import sys; sys.path.insert(0, {here!r}); import test_supervisor as t; " \
           "t.hung_at_shutdown()"
    sup = Supervisor(tmp_path)
    c = sup.start(ProcSpec("world", (PY, "-c", code, "shoal.launch.cli")))
    sup.wait_for_line(c, "ready", 30)
    sup.shutdown(timeout=0.5)
    assert c.exit_code == -9 and c.signalled == ["SIGTERM", "SIGUSR1", "SIGKILL"]
    err = c.err_path.read_text()
    assert "hung_at_shutdown" in err and "Current thread" in err


def test_children_get_single_threaded_numeric_pools_unless_the_user_chose(tmp_path):
    from shoal.launch.processes.supervisor import THREAD_POOLS, child_env

    env = child_env({"PATH": "/bin", "OMP_NUM_THREADS": "4"})
    assert env["OMP_NUM_THREADS"] == "4" and env["PATH"] == "/bin"
    assert all(env[k] == "1" for k in THREAD_POOLS if k != "OMP_NUM_THREADS")
    sup = Supervisor(tmp_path, env=child_env())
    c = sup.start(ProcSpec("x", (PY, "-c", "import os; print(os.environ['OPENBLAS_NUM_THREADS'])")))
    c.popen.wait(20)
    assert c.out_path.read_text().strip() == __import__("os").environ.get("OPENBLAS_NUM_THREADS",
                                                                          "1")
