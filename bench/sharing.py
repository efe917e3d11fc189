"""Cost of the sharing phase (Alg. 1 line 4 + digest agreement), in memory, real channel model.

    /work/venv/bin/python bench/sharing.py [--n 6 10 21 55] [--seeds 5] [--loss 0.2]
    /work/venv/bin/python bench/sharing.py --macs none aloha csma tdma [--max-s 1200]
    /work/venv/bin/python bench/sharing.py --n 10 --macs tdma --strategy share_pace=duty

For each swarm size N and seed: N vehicles spawned at random (density kept constant: a
square of side 3 * sqrt(N) m, Assumption 1 holds), the default channel (500 bit/s, 64-byte
packets, 20 % loss), the in-memory harness of tests/vehicle (kinematic fake world, real
``AcousticChannel``, real ``Vehicle``s).  Measured per vehicle, over the time it spent in
the ``share`` phase: transmissions and bytes it put on the medium (its own table, repairs
of others' tables, heartbeats); and the sim seconds from the last vehicle entering
``share`` (the last scan finished) until the last vehicle planned (agreement reached by
everyone).  Prints a markdown table (mean over seeds; max over vehicles and seeds).

With ``--macs``: the shared medium on (``channel.collisions = "overlap"``, half-duplex
modems) and one row per N and MAC (``channel.mac``), with the packets lost at the receivers
to collisions and to half-duplex per vehicle (until the last plan); a run that has not
agreed by ``--max-s`` sim seconds counts as not agreed.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

from shoal import scenario, spawn
from shoal.vehicle import acoustic as ac

ROOT = Path(__file__).resolve().parents[1]


def _harness():
    spec = importlib.util.spec_from_file_location("harness", ROOT / "tests/vehicle/harness.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["harness"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod.Harness


def one(n: int, seed: int, loss: float, mac: str | None = None, max_s: float = 3000.0,
        strategy: dict | None = None, dt: float | None = None) -> dict:
    side = 3.0 * math.sqrt(n)
    channel = {"loss": loss, "collisions": "none"} if mac is None else {"loss": loss, "mac": mac}
    sc = scenario.from_dict({
        "name": f"share-{n}", "seed": seed, "channel": channel, "strategy": strategy or {},
        "swarm": {"count": n, "spawn": {"area": [[0.0, 0.0], [side, side]],
                                        "min_separation": 1.5}}})
    poses = {p.id: (p.x, p.y, p.heading_deg) for p in spawn.initial_poses(sc)}
    # the harness steps at the world's dt (as the runners do) unless told: a TDMA release
    # is up to one step late, and the slot has room for one world step only
    h = _harness()(sc, poses, seed=seed, dt=dt or sc.world.dt)
    entered, planned = {}, {}

    def watch(h) -> bool:
        for v, veh in h.vehicles.items():
            if veh.phase == "share" and v not in entered:
                entered[v] = h.t
            if veh.plan is not None and v not in planned:
                planned[v] = h.t
        return len(planned) == n

    h.run(max_s, stop=watch, every=0.1)
    dropped = h.channel.accounting()["packets_dropped"]
    c = [h.vehicles[v].counters for v in h.ids]
    pk = np.array([x["tx_packets_share"] for x in c])
    by = np.array([x["tx_bytes_share"] for x in c])
    epochs = {h.vehicles[v].epoch for v in h.ids}
    return {"ok": len(planned) == n and len(epochs) == 1,
            "coll": dropped.get("collision", 0) / n, "hd": dropped.get("half_duplex", 0) / n,
            "pk_mean": pk.mean(), "pk_max": pk.max(), "by_mean": by.mean(), "by_max": by.max(),
            "t_agree": max(planned.values()) - max(entered.values()) if planned else math.nan,
            "t_plan": max(planned.values()) if planned else math.nan,
            "frags": float(np.mean([len(ac.encode_table(
                (0, 0), v, h.vehicles[v].sharing.tables[v], 64)) for v in h.ids
                if h.vehicles[v].sharing is not None and v in h.vehicles[v].sharing.tables]
                or [math.nan]))}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[6, 10, 21, 55])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--loss", type=float, default=0.2)
    p.add_argument("--macs", nargs="+", choices=scenario.MACS[1:],
                   help="shared medium on, one row per MAC")
    p.add_argument("--max-s", type=float, default=3000.0, help="sim seconds per run, at most")
    p.add_argument("--dt", type=float, default=None,
                   help="harness step (s); default the scenario's world.dt (0.05)")
    p.add_argument("--strategy", action="append", default=[], metavar="KEY=VALUE",
                   help="a strategy switch for every run, e.g. share_pace=duty")
    a = p.parse_args()
    a.strategy = dict(kv.split("=", 1) for kv in a.strategy)
    if a.macs:
        return medium_table(a)
    print(f"sharing phase, channel 500 bit/s, 64-byte packets, loss {a.loss:.0%}, "
          f"{a.seeds} seeds per N\n")
    print("| N | agreed | table frags | packets/vehicle mean (max) | bytes/vehicle mean (max) "
          "| sim s to agreement mean (max) | sim s to last plan | wall s/run |")
    print("|---|---|---|---|---|---|---|---|")
    for n in a.n:
        rows, t0 = [], time.perf_counter()
        for seed in range(a.seeds):
            rows.append(one(n, seed, a.loss, strategy=a.strategy, dt=a.dt))
        wall = (time.perf_counter() - t0) / a.seeds
        ok = sum(r["ok"] for r in rows)

        def m(key, rows=rows):
            return float(np.mean([r[key] for r in rows]))

        def mx(key, rows=rows):
            return float(np.max([r[key] for r in rows]))
        print(f"| {n} | {ok}/{len(rows)} | {m('frags'):.1f} | {m('pk_mean'):.1f} "
              f"({mx('pk_max'):.0f}) | {m('by_mean'):.0f} ({mx('by_max'):.0f}) | "
              f"{m('t_agree'):.1f} ({mx('t_agree'):.1f}) | {m('t_plan'):.1f} | {wall:.1f} |")
        sys.stdout.flush()
    return 0


def medium_table(a) -> int:
    print(f"sharing phase on one shared medium (collisions overlap, half-duplex), 500 bit/s, "
          f"64-byte packets, loss {a.loss:.0%}, {a.seeds} seeds, runs cut at {a.max_s:.0f} s\n")
    print("| N | MAC | agreed | sim s to agreement mean (max) | packets/vehicle mean (max) "
          "| collisions/vehicle | half-duplex/vehicle | wall s/run |")
    print("|---|---|---|---|---|---|---|---|")
    for n in a.n:
        for mac in a.macs:
            t0 = time.perf_counter()
            rows = [one(n, seed, a.loss, mac, a.max_s, a.strategy, a.dt)
                    for seed in range(a.seeds)]
            wall = (time.perf_counter() - t0) / a.seeds
            ok = [r for r in rows if r["ok"]]
            t = [r["t_agree"] for r in ok]
            ts = f"{np.mean(t):.1f} ({np.max(t):.1f})" if t else "-"
            print(f"| {n} | {mac} | {len(ok)}/{len(rows)} | {ts} | "
                  f"{np.mean([r['pk_mean'] for r in rows]):.1f} "
                  f"({np.max([r['pk_max'] for r in rows]):.0f}) | "
                  f"{np.mean([r['coll'] for r in rows]):.1f} | "
                  f"{np.mean([r['hd'] for r in rows]):.1f} | {wall:.1f} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
