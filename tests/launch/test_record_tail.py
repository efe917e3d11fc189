"""The launcher's end-of-record barrier: after the world exits, it drains until every Rx
the world's report says it published is in the record (launch/processes/execute.py
``Launch._drain_world_tail``), and says so when they never come."""

import json
from collections import Counter
from types import SimpleNamespace

from shoal import wire
from shoal.launch.analysis.recorder import Recorder
from shoal.launch.processes.launch import Launch


class Progress:
    def __init__(self):
        self.messages = []

    def message(self, text):
        self.messages.append(text)


def launch_with(tmp_path, traffic, arrivals):
    """A Launch whose bus delivers one more Rx on each drain() from ``arrivals`` on."""
    (tmp_path / "world.json").write_text(json.dumps({"traffic": traffic}))
    la = Launch.__new__(Launch)
    la.out, la.session, la.progress, la.tail = tmp_path, object(), Progress(), None
    la.failure = None
    la.recorder = Recorder(tmp_path / "run.mcap")
    la.state = SimpleNamespace(by_kind=Counter())  # the run state counts what is recorded
    calls = iter(range(10**9))

    def drain():
        if next(calls) < arrivals:
            return 0  # a router that forwards nothing for a while
        rx = wire.Rx(dst=1, src=2, pid=la.state.by_kind["Rx"], t_sent=0.0, t=1.0,
                     payload=b"x")
        la.recorder.write("shoal/r/agent/1/rx", rx, 0)
        la.state.by_kind["Rx"] += 1
        return 1

    la.drain = drain
    return la


def test_the_barrier_waits_for_every_rx_the_world_published(tmp_path):
    la = launch_with(tmp_path, {"packets_delivered": 5, "duplicates": 2}, arrivals=20)
    la._drain_world_tail(timeout=5.0)
    assert la.state.by_kind["Rx"] == 7  # no more than it needed
    assert la.tail["rx_published"] == la.tail["rx_recorded"] == 7
    assert la.progress.messages == [] and la.failure is None
    la.recorder.close()


def test_missing_rx_end_the_wait_and_fail_the_run(tmp_path):
    la = launch_with(tmp_path, {"packets_delivered": 3, "duplicates": 0}, arrivals=10**9)
    la._drain_world_tail(timeout=0.2)
    assert la.tail["rx_recorded"] == 0 and la.tail["rx_published"] == 3
    assert 0.2 <= la.tail["waited_s"] < 2.0
    assert "misses 3 of the 3 Rx" in la.failure  # exit 1: it cannot happen in a healthy run
    la.recorder.close()


def test_no_world_report_means_no_wait(tmp_path):
    la = launch_with(tmp_path, {}, arrivals=0)
    (tmp_path / "world.json").unlink()
    la._drain_world_tail(timeout=5.0)
    assert la.tail == {"rx_published": 0, "rx_recorded": 0, "waited_s": la.tail["waited_s"]}
    assert la.tail["waited_s"] < 0.5
    la.recorder.close()
