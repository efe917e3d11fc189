"""How far an in-process run of a big swarm gets, phase by phase (docs/scaling.md).

    python bench/inproc_phases.py N [--sim S] [--wall W] [--every E] [--density D]

paper-matlab-10 rescaled to N vehicles (at D times its density, as bench/scale.py), run
with :class:`~shoal.launch.inproc.runner.InprocRun` (no recording) until S sim s or W wall s; every
E sim s one line: sim t, wall s since the start, the phase counts, swarm-wide counters
(heartbeats and table fragments sent, repairs queued, plans made) and the tables held per
vehicle (min / median / max of N).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

from shoal import scenario as sc
from shoal.launch.experiments import scaling
from shoal.launch.inproc import runner as inproc
from shoal.launch.inputs import scenarios

COUNTERS = ("tx_hb", "tx_tab", "retransmits", "repairs_sent", "plans", "rx_hb", "rx_tab")


def line(r: inproc.InprocRun, wall: float) -> str:
    c: Counter[str] = Counter()
    held = []
    for a in r.adapters.values():
        v = a.vehicle
        c.update({k: v.counters[k] for k in COUNTERS})
        if v.sharing is not None:
            held.append(len(v.sharing.tables))
    held.sort()
    tabs = f"{held[0]}/{held[len(held) // 2]}/{held[-1]}" if held else "-"
    return (f"t={r.world.t:6.1f}  wall={wall:6.1f}  {dict(r.state.phase_counts())}  "
            f"{dict(c)}  tables held {tabs}")


def main() -> int:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("n", type=int)
    a.add_argument("--sim", type=float, default=300.0)
    a.add_argument("--wall", type=float, default=280.0)
    a.add_argument("--every", type=float, default=10.0)
    a.add_argument("--density", type=float, default=2.0)
    args = a.parse_args()
    base, _ = scenarios.load("paper-matlab-10")
    d = sc.to_dict(scaling.scaled(base, args.n, args.density))
    d["run"]["max_sim_s"] = args.sim
    r = inproc.InprocRun(sc.from_dict(d), "bench", None, record=False)
    t0, last = time.perf_counter(), 0.0
    while r.world.t < args.sim - 1e-9 and time.perf_counter() - t0 < args.wall:
        r.step()
        if r.world.t - last >= args.every - 1e-9:
            last = r.world.t
            print(line(r, time.perf_counter() - t0), flush=True)
    print(line(r, time.perf_counter() - t0), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
