"""Which vehicles of a big swarm are still looping at the end, and why (docs/scaling.md,
"Why big swarms do not finish").

    python bench/loopers.py N [--density D] [--seed S] [--sim T] [--set k=v ...] [--logs K]

paper-matlab-10 rescaled to N vehicles at D times its density (the layout of
bench/scale.py and bench/inproc_phases.py), run in process (no recording) to T sim s or
completion.  Prints the arrived and the not-arrived vehicles side by side (hampered,
escapes, detours, hull stops, loops, distance to the slot by dead reckoning), a line per
vehicle not arrived, and the last K lines of its log.  Deterministic (in process); the
wall time printed is not a measurement (shared cores).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from shoal import scenario as sc
from shoal.launch.experiments import scaling
from shoal.launch.inproc import runner as inproc
from shoal.launch.inputs import scenarios


def scaled(n: int, density: float, seed: int, sim: float, sets: list[str]) -> sc.Scenario:
    base, _ = scenarios.load("paper-matlab-10", seed=seed)
    d = sc.to_dict(scaling.scaled(base, n, density))
    d["run"]["max_sim_s"] = sim
    return sc.from_dict(sc.apply_overrides(d, sets))


def rows(r: inproc.InprocRun) -> list[dict]:
    out = []
    for vid, a in sorted(r.adapters.items()):
        v, c = a.vehicle, a.vehicle.ctx
        if c is None:
            out.append({"id": vid, "phase": v.phase})
            continue
        err = float(np.hypot(*(c.slot - c.position())))
        out.append({"id": vid, "phase": v.phase, "ord": c.plan.ord_of.get(vid),
                    "hampered": c.hampered, "escapes": c.escapes, "detours": c.detours,
                    "hull_stops": c.hull_stops, "member_stops": c.member_stops,
                    "loops": c.loops, "to_slot_m": err, "log": list(c.log)})
    return out


def main() -> int:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("n", type=int)
    a.add_argument("--density", type=float, default=2.0)
    a.add_argument("--seed", type=int, default=7)
    a.add_argument("--sim", type=float, default=900.0)
    a.add_argument("--set", action="append", default=[], dest="sets")
    a.add_argument("--logs", type=int, default=12)
    args = a.parse_args()
    s = scaled(args.n, args.density, args.seed, args.sim, args.sets)
    r = inproc.InprocRun(s, "bench", None, record=False)
    t0 = time.perf_counter()
    done = r.run()
    rs = rows(r)
    print(f"N={args.n} density={args.density} seed={args.seed} {' '.join(args.sets)}: "
          f"{'complete' if done else 'not complete'} at t={r.world.t:.1f} s "
          f"({time.perf_counter() - t0:.0f} s of wall)")
    keys = ("hampered", "escapes", "detours", "hull_stops", "member_stops", "loops", "to_slot_m")
    print(f"| group | n | {' | '.join(keys)} |\n|" + "---|" * (len(keys) + 2))
    for name, group in (("arrived", [x for x in rs if x["phase"] == "arrived"]),
                        ("not arrived", [x for x in rs if x["phase"] != "arrived"])):
        got = [x for x in group if "loops" in x]
        means = [f"{np.mean([float(x[k]) for x in got]):.2f}" if got else "-" for k in keys]
        print(f"| {name} | {len(group)} | {' | '.join(means)} |")
    for x in rs:
        if x["phase"] != "arrived":
            print(f"\n== {x['id']} {x['phase']} " + " ".join(
                f"{k}={x[k]:.2f}" if isinstance(x.get(k), float) else f"{k}={x.get(k)}"
                for k in ("ord",) + keys))
            for line in x.get("log", [])[-args.logs:]:
                print("   ", line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
