"""Formations in cluttered water: generated families x sizes x seeds, in process (issue #14).

    python bench/clutter.py                                  # the reduced grid (below)
    python bench/clutter.py --families reef,grid --sizes 10,21,31,55 --seeds 1-50 --jobs 2
    python bench/clutter.py --shipped                        # the shipped scenarios as well
    python bench/clutter.py --json out.json                  # every run's row as well
    python bench/clutter.py --load out.json                  # the table of saved rows

Each run is ``shoal run FILE --inproc --no-record --seed S`` in its own process (so
``--jobs`` runs that many at once); FILE is the family's shipped scenario with its count and
area scaled to N (:func:`family`), written as JSON.  The seed is the scenario's seed, which
is also the generators' (``[generate]``): every seed is a new reef, grid phase, spawn.
Channel: the per-link one (``channel.collisions = "none"``) at every N, so the table
measures the geometry and not the shared medium's MAC (swarm-55 does the same; the shipped
scenarios run as shipped).

Columns: runs = seeds whose generated scenario is valid / seeds tried (a seed whose
field leaves no connected camera graph exits 2 and is not run: Assumption 1); converged (formation complete); pairs in bounds = child/parent pairs within
25 % distance and 40 % angle error (the paper's bounds) over all runs; worst and p99 of
|d_re - d_e| / d_e and |phi_re - phi_e| / phi_e over all pairs; t_cvg median and p95
(converged runs); p95 of t_cvg / t_lb; escapes (sum); hull-hull contacts above 0.3 m/s
(sum, world.json).  In-process runs are deterministic; the wall column is not (shared cores).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from shoal import scenario_io

FAMILIES = ("reef", "grid", "corridor", "clusters", "line", "centroid")
SHIPPED = ("reef-dense-21", "corridor-12", "clusters-31", "grid-15", "centroid-10", "line-10",
           "reef-10", "open-water-10", "paper-matlab-10", "swarm-21")
BASE = {"reef": "reef-dense-21", "grid": "grid-15", "corridor": "corridor-12",
        "clusters": "clusters-31", "line": "line-10", "centroid": "centroid-10"}
D_BOUND, PHI_BOUND, CONTACT_MPS = 0.25, 0.40, 0.3


def layers(n: int) -> int:
    """Layers of the pyramid that holds n slots."""
    return math.ceil((math.sqrt(8 * n + 1) - 1) / 2)


def family(name: str, n: int) -> dict:
    """The raw scenario of family ``name`` at ``n`` vehicles: the shipped one, rescaled so
    each vehicle has about the same water (27 m^2 in a square, as swarm-55; the corridor as wide as the
    pyramid plus 5 m)."""
    raw, _ = scenario_io.raw_table(BASE[name])
    raw["name"] = f"{name}-{n}"
    raw["swarm"] = {**raw["swarm"], "count": n}
    h = round(2.6 * math.sqrt(n), 1)
    area = [[-h, -h], [h, h]]
    d_e = raw.get("pattern", {}).get("d_e", 3.5)
    if name == "corridor":
        width = d_e * (layers(n) - 1) + 5.0
        yh = width / 2 - 1.5
        xh = round(27.0 * n / (4 * yh), 1)
        area = [[-xh, -yh], [xh, yh]]
        raw["generate"]["obstacles"] = {**raw["generate"]["obstacles"], "width": width}
    elif name == "clusters":
        big = 1.5 * math.sqrt(math.ceil((n - 3) / 2)) * 0.9 + 1.5
        area = [[-(2 * big + 8.0), -(big + 0.5)], [2 * big + 8.0, big + 0.5]]
    elif name == "line":
        area = [[-1.35 * n, -4.0], [1.35 * n, 4.0]]
    raw["swarm"]["spawn"] = {**raw["swarm"]["spawn"], "area": area}
    raw["channel"] = {**raw.get("channel", {}), "collisions": "none"}
    raw["run"] = {**raw.get("run", {}), "max_sim_s": 1800.0}
    return raw


def row_of(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    w = json.loads((out / "world.json").read_text())
    kids = s.get("metrics", {}).get("per_child", [])
    hull = [c for c in w.get("contacts", []) if c.get("b", 0) != 0]
    return {"converged": bool(s.get("converged")), "t_cvg": s.get("t_cvg_s"),
            "ratio": s.get("t_cvg_over_t_lb"),
            "rel_d": [abs(k["rel_d"]) for k in kids], "rel_phi": [abs(k["rel_phi"]) for k in kids],
            "escapes": sum(v.get("escapes", 0) for v in s.get("vehicles", [])),
            "contacts": sum(c["max_speed"] > CONTACT_MPS for c in hull),
            "wall": s.get("wall_s")}


def run_one(case: tuple[str, int, int], sets: list[str]) -> dict:
    fam, n, seed = case
    with tempfile.TemporaryDirectory() as tmp:
        if n:
            spec = Path(tmp) / f"{fam}-{n}.json"
            spec.write_text(json.dumps(family(fam, n)))
        else:
            spec = fam
        argv = [sys.executable, "-m", "shoal.launch.cli", "run", str(spec), "--inproc",
                "--no-record", "--progress", "never", "--seed", str(seed),
                "--out", str(Path(tmp) / "out")]
        for kv in sets:
            argv += ["--set", kv]
        r = subprocess.run(argv, capture_output=True, text=True)
        try:
            row = row_of(Path(tmp) / "out")
        except (OSError, json.JSONDecodeError, KeyError):
            row = {"error": f"exit {r.returncode}: {r.stderr.strip()[-300:]}"}
    return {"family": fam, "n": n, "seed": seed, **row}


def _pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def table(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["family"], r["n"]), []).append(r)
    head = (f"| {'case':<22} | runs | conv | pairs in bounds | worst d / phi | p99 d / phi "
            f"| t_cvg med / p95 s | p95 t/t_lb | esc | contacts |")
    out = [head, "|" + "|".join("---" for _ in range(10)) + "|"]
    for (fam, n), rs in groups.items():
        gen = [r for r in rs if "exit 2:" not in r.get("error", "")]
        ok = [r for r in gen if "error" not in r]
        d = np.concatenate([r["rel_d"] for r in ok] or [[]])
        p = np.concatenate([r["rel_phi"] for r in ok] or [[]])
        inb = np.mean((d <= D_BOUND) & (p <= PHI_BOUND)) if len(d) else float("nan")
        conv = [r for r in ok if r["converged"]]
        t = [r["t_cvg"] for r in conv if r["t_cvg"] is not None]
        ratio = [r["ratio"] for r in conv if r["ratio"] is not None]
        case = f"{fam}-{n}" if n else f"shipped {fam}"
        out.append(
            f"| {case:<22} | {len(gen)}/{len(rs)} | {len(conv)}/{len(gen)} | {inb:>14.1%} "
            f"| {d.max() if len(d) else float('nan'):.0%} / {p.max() if len(p) else float('nan'):.0%} "
            f"| {_pct(d, 99):.0%} / {_pct(p, 99):.0%} "
            f"| {_pct(t, 50):.0f} / {_pct(t, 95):.0f} | {_pct(ratio, 95):.2f} "
            f"| {sum(r['escapes'] for r in ok)} | {sum(r['contacts'] for r in ok)} |"
            + (f" {len(gen) - len(ok)} failed" if len(ok) < len(gen) else ""))
    return "\n".join(out)


def _ints(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--sizes", default="10,21,31")
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--shipped", action="store_true", help="run the shipped scenarios too")
    ap.add_argument("--only-shipped", action="store_true")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--json", type=Path, help="write every run's row here")
    ap.add_argument("--load", type=Path, help="print the table of rows saved by --json")
    a = ap.parse_args(argv)
    if a.load:
        print(table(json.loads(a.load.read_text())))
        return 0
    fams = [f for f in a.families.split(",") if f]
    bad = [f for f in fams if f not in FAMILIES]
    if bad:
        ap.error(f"--families: unknown {', '.join(bad)}; known: {', '.join(FAMILIES)}")
    cases = [] if a.only_shipped else [(f, n, s) for n in _ints(a.sizes) for f in fams
                                       for s in _ints(a.seeds)]
    if a.shipped or a.only_shipped:
        cases += [(name, 0, scenario_io.load(name).seed) for name in SHIPPED]
    t0 = time.monotonic()
    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(lambda c: run_one(c, a.sets), cases))
    if a.json:
        a.json.write_text(json.dumps(rows) + "\n")
    print(table(rows))
    print(f"{len(rows)} runs, {time.monotonic() - t0:.0f} s wall with --jobs {a.jobs} "
          "(shared cores: wall-clock is not a measurement)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
