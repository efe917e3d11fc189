"""The paper's numbers from sweep directories (docs/results.md): Fig. 7, Table 1, assignments.

    python bench/paper.py --fig7 runs/fig7 --table1 runs/table1 --assign runs/assign

Reads only ``results.csv`` and each run's ``summary.json`` (nothing is rerun):

* ``--fig7 DIR``: over every child of every run, the signed ``(d_re - d_e) / d_e`` and
  ``(phi_re - phi_e) / phi_e`` (paper Fig. 7): percentiles, the maxima of their absolute
  values, the share of children within the paper's 25 % / 40 %; per-run maxima; how many
  runs converged (the errors of a run that did not converge are its state at max_sim_s).
  The signed angle error (``rel_phi_signed``: below -100 % on the wrong side of the
  parent's axis) and the children on the wrong side are printed too, and the runs are
  split in classes (:func:`run_class`: not converged, a slot by a rock, a hampered vehicle,
  neither) with each class's per-run maxima.
* ``--table1 DIR``: per profile, controller and consensus stop, over the seeds: the
  per-run maxima of the two errors (median, max) and t_cvg (min-max, median) of the
  converged runs, next to the paper; then the ratio of the median t_cvg's (consensus /
  hybrid) per profile.
* ``--assign DIR``: per assignment: converged, t_cvg (median, min-max), distance travelled
  (total per run, mean), crossing pairs of the planned legs (mean, runs with any).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from shoal.launch.analysis import results

PAPER = {"hybrid": (0.2514, 0.3998, "2-10 min"), "consensus": (0.4004, 0.4696, "12-20 min")}


def summaries(d: Path) -> list[dict]:
    out = []
    for p in sorted((d / "runs").glob("*/summary.json")):
        try:
            out.append(json.loads(p.read_text()))
        except (OSError, ValueError):
            pass
    return out


def children(s: dict) -> list[dict]:
    """The run's per-child errors with the signed angle: summary.json's own, or (a summary
    written before it carried them) recomputed from its final poses, ords and axis by
    ``shoal.metrics.formation_errors``, the function that wrote the rest."""
    per = s["metrics"]["per_child"]
    if not per or "rel_phi_signed" in per[0]:
        return per
    from shoal import metrics
    from shoal import scenario as sc
    from shoal.ids import VehicleId
    from shoal.launch.analysis import summary as sm

    vs = [v for v in s["vehicles"] if v.get("ord") is not None and v.get("final")]
    fe = metrics.formation_errors(
        {VehicleId(v["id"]): tuple(v["final"][:2]) for v in vs},
        {VehicleId(v["id"]): v["ord"] for v in vs},
        sm.parent_ords(sc.from_dict(s["scenario"]), len(s["members"]) or len(vs)),
        float(s["pattern"]["axis_deg"]), s["pattern"]["d_e"], s["pattern"]["phi_e_deg"])
    return [{"rel_d": c.rel_d, "rel_phi": c.rel_phi, "rel_phi_signed": c.rel_phi_signed,
             "wrong_side": c.wrong_side} for c in fe.per_child]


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
    kids = [children(s) for s in ss]
    sg = np.array([c["rel_phi_signed"] for k in kids for c in k])
    wrong = sum(bool(c["wrong_side"]) for k in kids for c in k)
    q = np.percentile(sg, [1, 5, 50, 95, 99])
    print(f"signed angle error: p1 {pct(q[0])} p5 {pct(q[1])} p50 {pct(q[2])} p95 {pct(q[3])} "
          f"p99 {pct(q[4])}; children on the wrong side of the parent's axis: {wrong} in "
          f"{sum(any(c['wrong_side'] for c in k) for k in kids)} runs; min signed "
          f"{pct(sg.min())}")
    classes(ss)
    bad = [s["run"] for s in ss if not s["converged"]]
    if bad:
        print(f"not converged: {', '.join(bad)}")


ROCK_NEAR_M = 0.6  # a slot this close to a rock's edge is "by a rock" (hull radius + margin)


def slot_rock_gap(s: dict) -> float:
    """The least distance from a planned slot to a rock's edge in the run (inf: none)."""
    rocks = [o["circle"] for o in s["scenario"].get("obstacles", []) if o.get("circle")]
    slots = [v["slot"] for v in s["vehicles"] if v.get("slot")]
    return min((float(np.hypot(sl[0] - r["center"][0], sl[1] - r["center"][1])) - r["radius"]
                for sl in slots for r in rocks), default=float("inf"))


def run_class(s: dict) -> str:
    """not converged | slot by a rock | hampered | clean (the first that holds)."""
    if not s["converged"]:
        return "not converged"
    if slot_rock_gap(s) < ROCK_NEAR_M:
        return "slot by a rock"
    if any(v.get("hampered") for v in s["vehicles"]):
        return "hampered"
    return "clean"


def classes(ss: list[dict]) -> None:
    by = defaultdict(list)
    for s in ss:
        by[run_class(s)].append(s)
    print(f"{'class':<16}{'runs':>5}{'max d med':>10}{'worst':>8}{'>25%':>5}"
          f"{'max phi med':>12}{'worst':>8}{'>40%':>5}{'wrong':>6}")
    for c in ("clean", "hampered", "slot by a rock", "not converged"):
        rs = by.get(c, [])
        if not rs:
            continue
        md = np.array([s["metrics"]["max_rel_distance_error"] or 0 for s in rs])
        mp = np.array([s["metrics"]["max_rel_angle_error"] or 0 for s in rs])
        w = sum(sum(bool(c["wrong_side"]) for c in children(s)) for s in rs)
        print(f"{c:<16}{len(rs):>5}{pct(np.median(md)):>10}{pct(md.max()):>8}"
              f"{int(np.sum(md > 0.25)):>5}{pct(np.median(mp)):>12}{pct(mp.max()):>8}"
              f"{int(np.sum(mp > 0.40)):>5}{w:>6}")


def grouped(d: Path, key: str) -> dict[str, list[dict]]:
    """The rows of ``d/results.csv`` by the value of column ``key``."""
    by = defaultdict(list)
    for r in results.read(d / "results.csv"):
        by[r[key]].append(r)
    return by


def label(s: dict) -> tuple[str, str]:
    """(profile, controller with its stop): how a Table 1 run was made."""
    st = s["scenario"]["strategy"]
    ctl = s["controller"]
    if ctl == "consensus":
        ctl += f" ({st.get('consensus_stop', 'early')} stop)"
    return st.get("profile", "shoal (before #15)"), ctl


def table1(d: Path) -> None:
    by = defaultdict(list)
    for s in summaries(d):
        by[label(s)].append(s)
    print(f"Table 1 ({d}):")
    print(f"{'profile':<8}{'controller':<27}{'runs':>5}{'conv':>5}{'max d med':>10}{'max d':>8}"
          f"{'paper':>8}{'max phi med':>12}{'max phi':>8}{'paper':>8}{'t_cvg min-max':>15}"
          f"{'median':>8}{'paper':>11}")
    med = {}
    for (prof, c), rs in sorted(by.items()):
        d_ = [s["metrics"]["max_rel_distance_error"] for s in rs
              if s["metrics"].get("max_rel_distance_error") is not None]
        p_ = [s["metrics"]["max_rel_angle_error"] for s in rs
              if s["metrics"].get("max_rel_angle_error") is not None]
        t = [s["t_cvg_s"] for s in rs if s.get("converged") and s.get("t_cvg_s")]
        pd, pp, pt = PAPER.get(c.split()[0], (None, None, "-"))
        span = f"{minutes(min(t))}-{minutes(max(t))} min" if t else "-"
        med[(prof, c)] = float(np.median(t)) if t else None
        print(f"{prof:<8}{c:<27}{len(rs):>5}{len(t):>5}{pct(np.median(d_) if d_ else None):>10}"
              f"{pct(max(d_) if d_ else None):>8}{pct(pd):>8}"
              f"{pct(np.median(p_) if p_ else None):>12}{pct(max(p_) if p_ else None):>8}"
              f"{pct(pp):>8}{span:>15}{minutes(np.median(t) if t else None):>8}{pt:>11}")
    print("median over the runs of the mean time per vehicle in each phase (s):")
    for (prof, c), rs in sorted(by.items()):
        phases = sorted({p for s in rs for p in s["metrics"]["time_per_phase_s"]})
        cells = [f"{p} {np.median([s['metrics']['time_per_phase_s'].get(p, {}).get('mean', 0.0) for s in rs]):.1f}"
                 for p in phases if p != "arrived"]
        loops = np.median([sum(v["loops"] for v in s["vehicles"]) / len(s["vehicles"]) for s in rs])
        print(f"  {prof:<8}{c:<27}" + ", ".join(cells) + f"; loops per vehicle {loops:.1f}")
    for (prof, c), m in sorted(med.items()):
        h = med.get((prof, "hybrid"))
        if c != "hybrid" and m and h:
            print(f"{prof}: t_cvg median {c} / hybrid = {m / h:.2f}"
                  f" (paper: 12-20 min against 2-10 min)")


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
