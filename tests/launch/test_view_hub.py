"""The view's hub: what a page is sent, from the bus messages of a run (no browser)."""

import numpy as np

from shoal import keys, wire
from shoal import scenario as sc
from shoal.launch.analysis.summary import parent_ords
from shoal.launch.view import hub as vh

RUN = "synthetic-1"


def scenario(n: int) -> sc.Scenario:
    return sc.from_dict({"name": "synthetic", "swarm": {"count": n, "spawn": {
                             "area": [[-20.0, -20.0], [20.0, 20.0]]}},
                         "pattern": {"d_e": 3.5, "phi_e_deg": 30.0},
                         "obstacles": [{"circle": {"center": [4.0, 5.0], "radius": 0.7}},
                                       {"polygon": [[0, 0], [1, 0], [0, 1]]}]})


def fed(syn, hub: vh.Hub, every: int = 50) -> list[dict]:
    ups = []
    for k, (key, msg) in enumerate(syn.msgs):
        hub.tap(key, msg)
        if k % every == every - 1:
            ups.append(hub.flush())
    ups.append(hub.flush())
    return ups


def test_every_truth_and_status_reaches_the_page_and_the_plan_is_the_runs(synthetic):
    syn = synthetic()
    hub = vh.Hub(scenario(syn.n), RUN)
    ups = fed(syn, hub)
    frames = [f for u in ups for f in u["frames"]]
    truths = [m for _, m in syn.msgs if isinstance(m, wire.Truth)]
    assert [f[0] for f in frames] == [m.t for m in truths]
    assert all(sorted(f[1][0::4]) == syn.ids for f in frames)  # every vehicle, every frame
    last = frames[-1][1]
    for p in truths[-1].poses:
        i = last[0::4].index(p.id)
        assert last[4 * i + 1: 4 * i + 4] == [p.x, p.y, p.heading_deg]
    statuses = [s for u in ups for s in u["status"]]
    assert len(statuses) == sum(isinstance(m, wire.Status) for _, m in syn.msgs)
    plan = [p for u in ups for p in u["plans"]][-1]
    slots = {v: (x, y) for v, o, x, y in plan["slots"]}
    assert set(slots) == set(syn.ids)
    for v in syn.ids:  # the synthetic run's own world slots (same anchor rule as summary)
        assert np.allclose(slots[v], syn.slot_world[v], atol=1e-9)
    par = parent_ords(scenario(syn.n), syn.n)
    vid_of = {o: v for v, o in syn.ord_of.items()}
    want = {(v, vid_of[par[syn.ord_of[v]]]) for v in syn.ids if par[syn.ord_of[v]] is not None}
    assert {tuple(x) for x in plan["links"]} == want
    m = [m for u in ups for m in u["metrics"]][-1]
    assert m[3] == {"arrived": syn.n}
    assert m[1] is not None and m[1] < 0.2  # the synthetic run ends close to its slots
    replay = vh.Hub(scenario(syn.n), RUN, live=False)
    fed(syn, replay)
    assert replay.snapshot()["frames"] == frames  # a replay's page gets every frame
    late = hub.snapshot()["frames"]  # a live page that connects late: one per sim second
    assert late[-1] == frames[-1] and late[0] == frames[0]
    assert all(b[0] - a[0] >= vh.HISTORY_FRAME_DT - 1e-9 for a, b in zip(late[:-2], late[1:-1], strict=True))
    assert len(late) <= frames[-1][0] / vh.HISTORY_FRAME_DT + 2


def test_a_flood_of_transmissions_is_thinned_and_counted_not_queued_without_bound():
    s = scenario(3)
    hub = vh.Hub(s, RUN)
    n = vh.MAX_QUEUED_TX + 500
    for k in range(n):
        hub.tap(keys.agent(RUN, 1, "tx"), wire.Tx(src=1, dst=0, seq=k + 1, t=k * 1e-3,
                                                  payload=b"x"))
        hub.tap(keys.agent(RUN, 1, "sense"), wire.Sense(dst=1, t=0.0, compass_deg=0.0))
    assert len(hub._tx) == vh.MAX_QUEUED_TX  # the recorder's side stays bounded
    up = hub.flush()
    assert len(up["tx"]) == vh.LIVE_TX_PER_UPDATE
    assert up["decimated"]["tx"] == n - vh.LIVE_TX_PER_UPDATE
    # evenly thinned: the rings that are sent span the whole flood
    ts = [t for t, _, _ in up["tx"]]
    assert ts == sorted(ts) and ts[-1] - ts[0] > 0.9 * (vh.MAX_QUEUED_TX - 1) * 1e-3


def test_replay_hub_keeps_every_transmission():
    hub = vh.Hub(scenario(3), RUN, live=False)
    for k in range(vh.LIVE_TX_PER_UPDATE * 2):
        hub.tap("k", wire.Tx(src=2, dst=0, seq=k + 1, t=float(k), payload=b""))
    assert len(hub.flush()["tx"]) == vh.LIVE_TX_PER_UPDATE * 2


def test_the_page_gets_the_scenarios_rocks_and_colours():
    s = scenario(3)
    init = vh.init_message(s, "live")
    assert init["scenario"]["rocks"] == [{"circle": [4.0, 5.0, 0.7]},
                                         {"polygon": [[0, 0], [1, 0], [0, 1]]}]
    assert init["colours"]["rock"] not in init["colours"]["phases"].values()
    assert len(set(map(tuple, init["colours"]["phases"].values()))) == len(vh.PHASE_RGB)
