"""The agent's session close cannot hang its exit (real zenoh sessions, one router process).

zenoh 1.10: a session whose FIFO subscriber is full while messages keep arriving does not
close (``close operation timed out`` after 10 s); at a run's end the world still sends Senses
to a stopping agent, and an agent that fell behind has a full queue."""

import socket
import threading
import time

import pytest

from shoal import zconf
from shoal.agents.process import close_bounded
from shoal.world import router

pytestmark = pytest.mark.system


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client(zenoh, ep):
    import argparse

    args = argparse.Namespace(mode="client", connect=[ep], listen=None, config=None, user=None,
                              password=None, connect_timeout_ms=5000)
    return zenoh.open(zconf.build(zenoh.Config, args))


def gave_up(vid, timeout_s):  # the agent's own give-up is os._exit, which would end pytest
    raise AssertionError(f"close did not return within {timeout_s} s")


def test_close_with_a_full_fifo_under_inflow_returns_fast():
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep = f"tcp/127.0.0.1:{free_port()}"
    rt = router.spawn(ep)
    try:
        agent, world = client(zenoh, ep), client(zenoh, ep)
        sub = agent.declare_subscriber("t/sense", zenoh.handlers.FifoChannel(10))
        pub = world.declare_publisher("t/sense", congestion_control=zenoh.CongestionControl.BLOCK)
        stop, sent = threading.Event(), [0]

        def flood():
            while not stop.is_set():
                pub.put(b"s" * 64)
                sent[0] += 1
                time.sleep(0.0005)

        th = threading.Thread(target=flood, daemon=True)
        th.start()
        deadline = time.monotonic() + 10
        while sent[0] < 200 and time.monotonic() < deadline:  # the FIFO (10) is long full
            time.sleep(0.05)
        assert sent[0] >= 20
        t0 = time.monotonic()
        close_bounded(agent, 1, [sub], timeout_s=8.0, give_up=gave_up)
        assert time.monotonic() - t0 < 3.0
        stop.set()
        th.join(5)
        world.close()
    finally:
        rt.terminate()
        rt.wait(10)
