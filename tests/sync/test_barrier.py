"""The world's barrier bookkeeping (world/barrier.py) and the host's timer steps, pure.

Properties: the world may step exactly when every synchronised vehicle's outputs for that
state are in, whatever order Acks and the Cmd / Tx they count arrive in; outputs take
effect r steps after the step that caused them, in (vehicle, order) order; a vehicle with
nothing to do is never waited for; dead and paused ones are not waited for."""

import itertools

import numpy as np
import pytest

from shoal import wire
from shoal.vehicle.host import step_of
from shoal.world import barrier as b

DT = 0.05


@pytest.mark.parametrize("seed", range(5))
def test_step_of_is_the_first_world_step_at_or_after_the_deadline(seed):
    rng = np.random.default_rng(seed)
    for at in np.concatenate([rng.uniform(0, 500, 2000), np.arange(0, 100) * DT]):
        j = step_of(float(at), DT)
        assert float(at) <= j * DT and (j == 0 or (j - 1) * DT < float(at))


def ack(vid, step, cmds=0, txs=0, timer=None, status=None):
    return wire.Ack(src=vid, step=step, cmds=cmds, txs=txs, timer=timer, status=status)


def test_nothing_sent_nothing_waited_for():
    bar = b.Barrier([1, 2, 3], DT, 1)
    assert all(not bar.waiting_for(k) for k in range(1, 50))


def test_a_step_waits_for_the_ack_of_the_step_r_before_and_its_outputs():
    bar = b.Barrier([1, 2], DT, 1)
    bar.sent(1, "sense")
    assert [s.dst for s in bar.steps_to_send(1, {1})] == [1]
    assert bar.waiting_for(1) == []  # the vehicles work on step 1 while the world steps
    assert bar.waiting_for(2) == [1]
    bar.ack(1, ack(1, 1, cmds=2, txs=1), 2)
    assert bar.waiting_for(2) == [1]  # the Cmd / Tx it counts have not arrived
    bar.output(1, "cmd", b"c1")
    bar.output(1, "tx", b"t1")
    assert bar.waiting_for(2) == [1]
    bar.output(1, "cmd", b"c2")
    assert bar.waiting_for(2) == []
    assert bar.take_due(1) == []
    assert bar.take_due(2) == [(1, "cmd", b"c1"), (1, "cmd", b"c2"), (1, "tx", b"t1")]


@pytest.mark.parametrize("perm", list(itertools.permutations(range(4)))[::5])
def test_any_arrival_order_gives_the_same_due_outputs(perm):
    events = [("ack", ack(2, 1, cmds=1, txs=1)), ("cmd", b"x"), ("tx", b"y"),
              ("ack", ack(1, 1, cmds=1))]
    extra = [("cmd1", b"z")]
    bar = b.Barrier([1, 2], DT, 1)
    for v in (1, 2):
        bar.sent(v, "rx")
    bar.steps_to_send(1, {1, 2})
    for kind, item in [events[i] for i in perm] + extra:
        if kind == "ack":
            bar.ack(item.src, item, 1)
        else:
            bar.output(1 if kind == "cmd1" else 2, kind[:3] if kind != "cmd1" else "cmd", item)
    assert bar.waiting_for(2) == []
    assert bar.take_due(2) == [(1, "cmd", b"z"), (2, "cmd", b"x"), (2, "tx", b"y")]


def test_a_timer_reported_in_an_ack_gets_its_step_and_is_waited_for():
    bar = b.Barrier([1], DT, 1)
    bar.sent(1, "sense")
    bar.steps_to_send(1, {1})
    late = bar.ack(1, ack(1, 1, timer=0.1), 2)  # due at step 2, which the world has made
    assert [(s.dst, s.step) for s in late] == [(1, 2)]
    assert bar.waiting_for(3) == [1]
    bar.ack(1, ack(1, 2, timer=0.5), 2)
    assert bar.waiting_for(3) == []
    assert [s.step for s in bar.steps_to_send(10, set())] == [10]  # 0.5 s = step 10


def test_dead_and_paused_vehicles_are_not_waited_for_and_a_dead_ones_outputs_are_lost():
    bar = b.Barrier([1, 2], DT, 1)
    for v in (1, 2):
        bar.sent(v, "sense")
    bar.steps_to_send(1, {1, 2})
    bar.ack(1, ack(1, 1, cmds=1), 1)
    bar.output(1, "cmd", b"c")
    bar.set_state(1, b.DEAD)
    bar.set_state(2, b.PAUSED)
    assert bar.waiting_for(5) == [] and bar.take_due(5) == []
    bar.output(1, "cmd", b"late")
    assert bar.ignored == 1


def test_a_vehicle_is_overdue_when_silent_past_the_grace_not_when_it_says_it_is_busy():
    """docs/sync.md "Hangs": a slow vehicle that keeps saying Busy is waited for (up to
    the busy limit); one that falls silent is stalled after the grace, however long it
    had been busy before."""
    p = b.Peer(1)
    for _ in range(30):  # 30 s of waiting, a Busy every second
        assert p.overdue(1.0, grace_s=2.5, busy_limit_s=60.0) is None
        p.silent = 0.0  # what a Busy does (world/loop.py _busy)
    assert p.waited == 30.0
    assert p.overdue(1.0, 2.5, 60.0) is None and p.overdue(1.0, 2.5, 60.0) is None
    assert p.overdue(1.0, 2.5, 60.0).startswith("no answer for 3.0")  # silent 3 s > 2.5
    p.heard()
    assert (p.waited, p.silent) == (0.0, 0.0)
    answers = []
    while not any(answers):
        answers.append(p.overdue(1.0, 2.5, 60.0))
        p.silent = 0.0
    assert len(answers) == 61 and answers[-1].startswith("busy, no answer for 61.0")
