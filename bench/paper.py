"""The paper's numbers from sweep directories (docs/results.md): Fig. 7, Table 1, assignments.

    python bench/paper.py --fig7 runs/fig7 --table1 runs/table1 --assign runs/assign

Reads only ``results.csv`` and each run's ``summary.json`` (nothing is rerun):

* ``--fig7 DIR``: over every child of every run, the signed ``(d_re - d_e) / d_e`` and
  ``(phi_re - phi_e) / phi_e`` (paper Fig. 7): percentiles, the maxima of their absolute
  values, the share of children within the paper's 25 % / 40 %; per-run maxima; how many
  runs converged (the errors of a run that did not converge are its state at max_sim_s).
* ``--table1 DIR``: per controller, over the seeds: the per-run maxima of the two errors
  (median, max) and t_cvg (min-max, median) of the converged runs, next to the paper.
* ``--assign DIR``: per assignment: converged, t_cvg (median, min-max), distance travelled
  (total per run, mean), crossing pairs of the planned legs (mean, runs with any).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from shoal.launch import results

PAPER = {"hybrid": (0.2514, 0.3998, "2-10 min"), "consensus": (0.4004, 0.4696, "12-20 min")}


def summaries(d: Path) -> list[dict]:
    out = []
    for p in sorted((d / "runs").glob("*/summary.json")):
        try:
            out.append(json.loads(p.read_text()))
        except (OSError, ValueError):
            pass
    return out


def pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def minutes(x) -> str:
    return "-" if x is None else f"{x / 60:.1f}"


def fig7(d: Path) -> None:
    ss = summaries(d)
    rd = np.array([c["rel_d"] for s in ss for c in s["metrics"]["per_child"]])
    rp = np.array([c["rel_phi"] for s in ss for c in s["metrics"]["per_child"]])
    conv = sum(bool(s["converged"]) for s in ss)
    print(f"Fig. 7 ({d}): {len(ss)} runs, {conv} converged, {len(rd)} child/parent pairs")
    print(f"{'':24}{'p1':>8}{'p5':>8}{'p50':>8}{'p95':>8}{'p99':>8}{'max |.|':>9}"
          f"{'within':>9}{'paper':>7}")
    for name, x, lim in (("(d_re-d_e)/d_e", rd, 0.25), ("(phi_re-phi_e)/phi_e", rp, 0.40)):
        q = np.percentile(x, [1, 5, 50, 95, 99])
        print(f"{name:<24}" + "".join(f"{pct(v):>8}" for v in q)
              + f"{pct(np.abs(x).max()):>9}{pct(np.mean(np.abs(x) <= lim)):>9}"
              + f"{pct(lim):>7}")
    md = np.array([s["metrics"]["max_rel_distance_error"] or 0 for s in ss])
    mp = np.array([s["metrics"]["max_rel_angle_error"] or 0 for s in ss])
    print(f"per-run maxima: distance median {pct(np.median(md))}, runs over 25 % "
          f"{int(np.sum(md > 0.25))}; angle median {pct(np.median(mp))}, runs over 40 % "
          f"{int(np.sum(mp > 0.40))}")
    bad = [s["run"] for s in ss if not s["converged"]]
    if bad:
        print(f"not converged: {', '.join(bad)}")


def grouped(d: Path, key: str) -> dict[str, list[dict]]:
    """The rows of ``d/results.csv`` by the value of column ``key``."""
    by = defaultdict(list)
    for r in results.read(d / "results.csv"):
        by[r[key]].append(r)
    return by


def table1(d: Path) -> None:
    by = grouped(d, "controller")
    print(f"Table 1 ({d}):")
    print(f"{'controller':<11}{'runs':>5}{'conv':>5}{'max d med':>10}{'max d':>8}{'paper':>8}"
          f"{'max phi med':>12}{'max phi':>8}{'paper':>8}{'t_cvg min-max':>15}{'median':>8}"
          f"{'paper':>11}")
    for c, rs in sorted(by.items()):
        d_ = [r["metrics.max_rel_distance_error"] for r in rs
              if r.get("metrics.max_rel_distance_error") is not None]
        p_ = [r["metrics.max_rel_angle_error"] for r in rs
              if r.get("metrics.max_rel_angle_error") is not None]
        t = [r["t_cvg_s"] for r in rs if r.get("converged") is True and r.get("t_cvg_s")]
        pd, pp, pt = PAPER.get(c, (None, None, "-"))
        span = f"{minutes(min(t))}-{minutes(max(t))} min" if t else "-"
        print(f"{c:<11}{len(rs):>5}{len(t):>5}{pct(np.median(d_) if d_ else None):>10}"
              f"{pct(max(d_) if d_ else None):>8}{pct(pd):>8}"
              f"{pct(np.median(p_) if p_ else None):>12}{pct(max(p_) if p_ else None):>8}"
              f"{pct(pp):>8}{span:>15}{minutes(np.median(t) if t else None):>8}{pt:>11}")


def assign(d: Path) -> None:
    by = grouped(d, "assignment")
    print(f"Assignments inside full runs ({d}):")
    print(f"{'assignment':<14}{'runs':>5}{'conv':>5}{'t_cvg med':>10}{'min-max':>14}"
          f"{'dist/run':>9}{'longest':>8}{'crossings':>10}{'runs w/ x':>10}")
    for a, rs in sorted(by.items()):
        t = [r["t_cvg_s"] for r in rs if r.get("converged") is True and r.get("t_cvg_s")]
        dist = [r["metrics.distance_total_m"] for r in rs if r.get("metrics.distance_total_m")]
        lng = [r["metrics.distance_longest_m"] for r in rs
               if r.get("metrics.distance_longest_m")]
        x = [r["crossings"] for r in rs if r.get("crossings") is not None]
        print(f"{a:<14}{len(rs):>5}{len(t):>5}"
              f"{(f'{np.median(t):.0f} s' if t else '-'):>10}"
              f"{(f'{min(t):.0f}-{max(t):.0f} s' if t else '-'):>14}"
              f"{(f'{np.mean(dist):.1f}' if dist else '-'):>9}"
              f"{(f'{np.mean(lng):.1f}' if lng else '-'):>8}"
              f"{(f'{np.mean(x):.2f}' if x else '-'):>10}{sum(v > 0 for v in x):>10}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fig7", type=Path)
    p.add_argument("--table1", type=Path)
    p.add_argument("--assign", type=Path)
    a = p.parse_args()
    for f, d in ((fig7, a.fig7), (table1, a.table1), (assign, a.assign)):
        if d is not None:
            f(d)
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
