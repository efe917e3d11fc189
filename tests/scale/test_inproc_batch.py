"""The in-process runner's per-step reception batches (RxBatch) and the plan memo.

A vehicle handed a step's receptions as one RxBatch must end in the same state as one
handed them one RxEvent at a time (each at its own Rx.t): only the moment its send queue
is emptied differs.  make_plan's memo must return equal plans that share no mutable
state."""

from collections import Counter

import numpy as np
import pytest

from shoal import scenario as sc
from shoal import wire
from shoal.launch.experiments import scaling
from shoal.launch.inproc import runner as inproc
from shoal.launch.inputs import scenarios
from shoal.vehicle import planning
from shoal.vehicle.events import RxBatch, RxEvent, SenseEvent, SetTimer


def _run(n=30, until=15.0):
    # the per-link channel: a batch needs several receptions in one step, which the shared
    # medium's TDMA (one sender at a time) never gives
    base, _ = scenarios.load("paper-matlab-10", ["channel.collisions=none"])
    r = inproc.InprocRun(sc.from_dict(sc.to_dict(scaling.scaled(base, n, 2.0))), "batch",
                         None, record=False)
    while r.world.t < until:
        r.iterate()
    return r


@pytest.fixture(scope="module")
def twins():
    return _run(), _run()


def _receive_state(v):
    sh = v.sharing
    return (v.phase, v.epoch, v.now, dict(v.p.timers), sorted(v.tables._repairs.items()),
            v.members.evidence.tolist(), dict(v.members.last_heard),
            Counter({k: n for k, n in v.counters.items() if k.startswith("rx")}),
            None if sh is None else (sorted(sh.tables.items()), dict(sh.announced),
                                     sh.held_mask, sh.vouched_mask))


def test_a_batch_leaves_the_vehicle_as_the_same_receptions_one_by_one(twins):
    one, many = twins  # two identical runs (same seed) in the sharing phase
    for _ in range(200):
        for run in (one, many):
            run._apply_due()
        out = one.world.step()
        assert [m for _, m in many.world.step()] == [m for _, m in out]
        step = one.world.steps
        senses: dict[int, list] = {}
        by_dst: dict[int, list] = {}
        for _, msg in out:
            if isinstance(msg, wire.Sense):
                senses.setdefault(int(msg.dst), []).append(msg)
            elif isinstance(msg, wire.Rx):
                by_dst.setdefault(int(msg.dst), []).append(msg)
        busy = {v: rxs for v, rxs in by_dst.items()
                if len(rxs) >= 2 and one.adapters[v].host.started}
        if len(busy) < 10:  # the same step in both: still twins
            for run in (one, many):
                for v in sorted(set(senses) | set(by_dst) | run._due_timers(step)):
                    run._deliver(run.adapters[v], step, senses.get(v, []), by_dst.get(v, []))
            continue
        for v, rxs in sorted(busy.items()):  # the property, on every busy vehicle
            a, b = one.adapters[v].vehicle, many.adapters[v].vehicle
            for sense in senses.get(v, []):
                a.handle(SenseEvent(sense), float(sense.t))
                b.handle(SenseEvent(sense), float(sense.t))
            assert _receive_state(a) == _receive_state(b)
            timers_a = {}
            for rx in rxs:
                timers_a.update({t.name: t.at for t in a.handle(RxEvent(rx), float(rx.t))
                                 if isinstance(t, SetTimer)})
            acts = b.handle(RxBatch(tuple(rxs)), float(rxs[-1].t))
            assert _receive_state(a) == _receive_state(b)
            assert timers_a == {t.name: t.at for t in acts if isinstance(t, SetTimer)}
        return
    pytest.fail("no step with 10 vehicles receiving 2+ packets")


def test_the_plan_memo_returns_equal_plans_that_share_no_mutable_state(twins):
    v = next(a.vehicle for a in twins[0].adapters.values())
    rng = np.random.default_rng(0)
    roster = list(range(1, 7))
    pts = rng.uniform(0, 8, (6, 2))
    tables = {i: tuple((j, float(pts[j - 1, 0] - pts[i - 1, 0]), float(pts[j - 1, 1]
                                                                        - pts[i - 1, 1]))
                       for j in roster if j != i) for i in roster}
    planning._plans.clear()
    a = planning.make_plan(tables, roster, (1, 1), 7, v.sc, v.algo)
    b = planning.make_plan(tables, roster, (1, 1), 7, v.sc, v.algo)
    assert a == b and len(planning._plans) == 1
    assert a.slot is not b.slot and a.positions is not b.positions
    a.slot[1] = (1e9, 1e9)  # one vehicle's copy changed: nobody else's
    c = planning.make_plan(tables, roster, (1, 1), 7, v.sc, v.algo)
    assert c.slot == b.slot != a.slot
    planning._plans.clear()
    assert planning.make_plan(tables, roster, (1, 1), 7, v.sc, v.algo) == b  # = unmemoised
    moved = dict(tables)
    moved[2] = tuple((j, x + 0.5, y) for j, x, y in tables[2])
    assert planning.make_plan(moved, roster, (1, 1), 7, v.sc, v.algo) != b
