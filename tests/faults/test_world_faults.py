"""The world's fault kinds (channel, camera, compass): the swizzle against an oracle, and
every kind during a whole swarm run (in-process, 3 seeds): the formation completes with
every vehicle, safety holds, the accounting is exact, and the fault left its trace."""

import math

import pytest

from shoal import keys, wire
from shoal.launch.experiments import faults as fault_runs
from shoal.world.sim import World

from .conftest import N, assert_safe_and_accounted, final_plan, small

SEEDS = (1, 2, 3)


@pytest.mark.parametrize("seed", SEEDS)
def test_swizzle_clogs_one_vehicle_at_a_time_then_heals_and_cuts_exactly_those_links(seed):
    s = small(seed, ["swizzle:10:3@1"], sets=["channel.loss=0.0"])
    w = World(s, "sw")
    events, sent = [], 0
    while w.t < 13.0:
        for key, m in w.step():
            if key == keys.world("sw", "event") and m.detail.get("kind") == "swizzle-step":
                events.append((m.t, frozenset(m.detail["clogged"])))
        if round(w.t * 20) % 10 == 5:  # submit at x.25 / x.75: never at a step's instant
            for v in range(1, N + 1):
                sent += 1
                w.handle(v, "tx", wire.encode(wire.Tx(src=v, dst=0, seq=sent, t=w.t,
                                                      payload=b"sw")))
    sizes = [len(c) for _, c in events]
    assert sizes == [1, 2, 3, 2, 1, 0]
    assert [t for t, _ in events] == pytest.approx([1.0 + 2.0 * i for i in range(6)])
    for (_, a), (_, b) in zip(events, events[1:], strict=False):
        assert len(a ^ b) == 1  # one vehicle clogged or healed per step
    assert events[2][1] == events[0][1] | events[1][1] | events[2][1]

    def clogged(t):
        cur = frozenset()
        for te, c in events:
            if te < t:
                cur = c
        return cur

    checked = 0
    for f in w.channel.fates:
        cut = bool({int(f.src), int(f.dst)} & clogged(f.t))
        assert (f.reason == "partition") == cut, (f, clogged(f.t))
        checked += 1
    assert checked == sent * (N - 1)
    assert any(f.reason == "partition" for f in w.channel.fates)


KINDS = {
    "partition": "partition:1,2|3,4,5:30@15",
    "partition-oneway": "partition-oneway:1,2|3,4,5:30@15",
    "loss": "loss:0.6:30@15",
    "delay": "delay:2.0:30@15",
    "duplicate": "duplicate:0.5:30@15",
    "reorder": "reorder:0.5:30@15",
    "swizzle": "swizzle:30@15",
    "blackout": "blackout:2:15@5",
    # 40 s: with strategy.crossing = "priority" vehicle 2 of seed 1 waits for its turn
    # through 5-25 s and sees nobody, so a 20 s window misread nothing (tested nothing)
    "misread": "misread:2:0.5:40@5",
    "compass-bias": "compass-bias:2:20@5",
}


def _check_trace(kind: str, r: dict) -> None:
    drops = r["traffic"]["packets_dropped"]
    cam = r["world"]["camera"]
    applied = [f for f in r["faults"] if f["event"] == "fault"]
    assert applied and applied[0]["t"] == pytest.approx(float(KINDS[kind].rsplit("@")[1]))
    if kind in ("partition", "partition-oneway", "swizzle"):
        assert drops.get("partition", 0) > 0
    if kind == "swizzle":
        steps = [f for f in applied if f["kind"] == "swizzle-step"]
        assert len(steps) == 2 * math.ceil(N / 2) and steps[-1]["clogged"] == []
    if kind == "loss":
        assert drops.get("loss", 0) > 0
    if kind == "duplicate":
        assert r["traffic"]["duplicates"] > 0
    if kind == "blackout":
        v2 = next(v for v in r["vehicles"] if v["id"] == 2)
        assert cam["ok"] < cam["frames"]
        assert v2["counters"].get("headings_missed", 0) > 0  # its scan lost headings
    if kind == "misread":
        assert cam["misreads"] > 0


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_each_world_fault_during_a_run_still_builds_the_pyramid_safely(kind, seed, tmp_path):
    s = small(seed, [KINDS[kind]])
    r = fault_runs.run_inproc(s, tmp_path / "run")
    assert r["crash"] is None
    assert r["converged"], r["end_reason"]
    assert r["liveness"]["ok"], r["liveness"]
    assert r["members"] == list(range(1, N + 1))
    assert sorted(final_plan(r).values()) == list(range(N))
    assert_safe_and_accounted(r)
    _check_trace(kind, r)
