"""``results.csv`` of a sweep: one row per run, its parameters and every scalar of its summary.

Columns, in this order: the parameter columns :data:`PARAMS` (run id, status, exit code,
error, scenario, N, seed, controller, assignment), the derived columns :data:`DERIVED`, then
every scalar leaf of ``summary.json`` under its dotted path (``metrics.max_rel_distance_error``,
``traffic.packets_dropped.loss``, ``metrics.time_per_phase_s.scan.mean`` ...), sorted.
Lists (vehicles, per-child errors, processes, faults, members) and the echoed scenario are
left out: they are in each run's own summary.json.  A run without a summary (a failure) has
only its parameter columns filled.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np

PARAMS = ("run_id", "status", "exit_code", "error", "scenario", "N", "seed", "controller",
          "assignment")
DERIVED = ("packets_per_vehicle", "bytes_per_vehicle", "transmissions_per_vehicle",
           "crossings", "members_n")
#: summary keys that are not flattened into columns
SKIP = ("scenario", "vehicles", "processes", "faults", "members", "t_lb_parts")


def flatten(d: dict, prefix: str = "", out: dict | None = None) -> dict:
    """Scalar leaves of a nested dict under dotted keys (lists and SKIP keys left out)."""
    out = {} if out is None else out
    for k, v in d.items():
        key = f"{prefix}{k}"
        if not prefix and k in SKIP:
            continue
        if isinstance(v, dict):
            flatten(v, key + ".", out)
        elif v is None or isinstance(v, bool | int | float | str):
            if key == "metrics.per_child":
                continue
            out[key] = v
    return out


def crossings(summary: dict) -> int | None:
    """Crossing pairs among the straight legs start -> slot of the final plan (world frame)."""
    from shoal.geometry import count_crossings

    legs = [(v["start"][:2], v["slot"]) for v in summary.get("vehicles", [])
            if v.get("start") and v.get("slot")]
    if len(legs) < 2:
        return None if not legs else 0
    a = np.array([p for p, _ in legs], float)
    b = np.array([q for _, q in legs], float)
    return int(count_crossings(a, b))


def derived(summary: dict) -> dict:
    n = max(1, len(summary.get("vehicles", [])))
    tr = summary.get("traffic", {}) or {}

    def per(key):
        v = tr.get(key)
        return None if v is None else v / n

    return {"packets_per_vehicle": per("packets_sent"), "bytes_per_vehicle": per("bytes_sent"),
            "transmissions_per_vehicle": per("transmissions"),
            "crossings": crossings(summary), "members_n": len(summary.get("members") or [])}


def row(params: dict, summary: dict | None) -> dict:
    """One results row: ``params`` (PARAMS keys) + derived + flattened summary."""
    out = {k: params.get(k) for k in PARAMS}
    if summary:
        out.update(derived(summary))
        out.update(flatten(summary))
    return out


def write(path: Path, rows: Iterable[dict]) -> list[str]:
    """Write the rows (union of columns, fixed order); return the header."""
    rows = list(rows)
    rest = sorted({k for r in rows for k in r} - set(PARAMS) - set(DERIVED))
    header = [*PARAMS, *DERIVED, *rest]
    tmp = Path(path).with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k)) for k in header})
    tmp.replace(path)
    return header


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    return v


def read(path: Path) -> list[dict]:
    """Rows back, with numbers as floats (ints stay floats), booleans as bools, blanks None."""
    with open(path, newline="") as f:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _parse(v: str):
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return float(v)
    except ValueError:
        return v


def summarise(rows: list[dict]) -> str:
    """A short table per (N, controller, assignment): converged/total, t_cvg, errors."""
    import numpy as np

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((int(r["N"]), r["controller"], r["assignment"]), []).append(r)
    lines = [f"{'N':>5} {'controller':<10} {'assign':<13} {'conv':>7} {'t_cvg med':>10} "
             f"{'t_cvg/t_lb':>10} {'max d':>7} {'max phi':>7} {'failed':>6}"]
    for (n, c, a), rs in sorted(groups.items()):
        conv = [r for r in rs if r.get("converged") is True]
        t = [r["t_cvg_s"] for r in conv if r.get("t_cvg_s") is not None]
        q = [r["t_cvg_over_t_lb"] for r in conv if r.get("t_cvg_over_t_lb") is not None]
        d = [r["metrics.max_rel_distance_error"] for r in rs
             if r.get("metrics.max_rel_distance_error") is not None]
        ph = [r["metrics.max_rel_angle_error"] for r in rs
              if r.get("metrics.max_rel_angle_error") is not None]
        fail = sum(r["status"] in ("failed", "bad_input") for r in rs)
        lines.append(
            f"{n:>5} {c:<10} {a:<13} {len(conv):>3}/{len(rs):<3} "
            f"{(f'{np.median(t):.0f} s' if t else '-'):>10} "
            f"{(f'{np.median(q):.1f}' if q else '-'):>10} "
            f"{(f'{100 * max(d):.1f}%' if d else '-'):>7} "
            f"{(f'{100 * max(ph):.1f}%' if ph else '-'):>7} {fail:>6}")
    return "\n".join(lines)
