"""Run shipped scenarios end to end with ``shoal run`` and print the closing-note table.

    python bench/runs.py                         # every shipped scenario, defaults
    python bench/runs.py paper-blender-6 open-water-10 --rtf 40
    python bench/runs.py paper-blender-6 --controllers hybrid consensus --seeds 1 2 3
    python bench/runs.py --inproc --set strategy.loop_scan=full   # in one process, fast

One ``shoal run`` at a time (real processes: router, world, one per vehicle), outputs in
``runs/bench/<name>-<controller>-<seed>``.  Columns: t_cvg, t_lb, t_cvg / t_lb, mean time
per phase (scan, share, transit, adwcc/consensus), the Table-1 maxima, wall seconds, the
achieved real-time factor, the exit code.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from shoal.launch.inputs import scenarios


def one(name: str, controller: str, seed: int | None, rtf: float | None, out: Path,
        extra: list[str], inproc: bool = False) -> dict:
    argv = [sys.executable, "-m", "shoal.launch.cli", "run", name, "--out", str(out),
            "--progress", "never", "--set", f"strategy.controller={controller}", *extra]
    if inproc:
        argv.append("--inproc")
    if seed is not None:
        argv += ["--seed", str(seed)]
    if rtf is not None:
        argv += ["--rtf", str(rtf)]
    r = subprocess.run(argv, capture_output=True, text=True)
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        s = {}
    s["_exit"] = r.returncode
    s["_stderr"] = r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else []
    return s


def fmt(x, spec="{:.1f}", none="-"):
    return none if x is None else spec.format(x)


def row(name: str, controller: str, s: dict) -> list[str]:
    m = s.get("metrics", {})
    ph = m.get("time_per_phase_s", {})
    loop = ph.get("adwcc") or ph.get("consensus") or {}
    return [name, controller, str(s.get("seed", "-")), str(len(s.get("vehicles", []))),
            "yes" if s.get("converged") else "no", fmt(s.get("t_cvg_s")), fmt(s.get("t_lb_s")),
            fmt(s.get("t_cvg_over_t_lb"), "{:.2f}"),
            *(fmt((ph.get(p) or {}).get("mean")) for p in ("scan", "share", "transit")),
            fmt(loop.get("mean")),
            fmt(m.get("max_rel_distance_error"), "{:.1%}"),
            fmt(m.get("max_rel_angle_error"), "{:.1%}"),
            fmt(s.get("wall_s")), fmt(s.get("rtf_achieved")), str(s["_exit"])]


HEAD = ["scenario", "controller", "seed", "N", "conv", "t_cvg", "t_lb", "ratio", "scan",
        "share", "transit", "loops", "max d", "max phi", "wall", "rtf", "exit"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", help="shipped scenario names (default: all)")
    p.add_argument("--controllers", nargs="+", default=["hybrid"])
    p.add_argument("--seeds", nargs="+", type=int, default=[None])
    p.add_argument("--rtf", type=float, default=None)
    p.add_argument("--out", default="runs/bench")
    p.add_argument("--set", action="append", default=[], help="extra --set for every run")
    p.add_argument("--inproc", action="store_true",
                   help="shoal run --inproc: one process, virtual clock (fast, deterministic)")
    a = p.parse_args()
    names = a.names or scenarios.shipped_names()
    extra = [x for kv in a.set for x in ("--set", kv)]
    rows = []
    for name in names:
        for ctl in a.controllers:
            for seed in a.seeds:
                out = Path(a.out) / f"{name}-{ctl}-{seed if seed is not None else 'default'}"
                s = one(name, ctl, seed, a.rtf, out, extra, a.inproc)
                rows.append(row(name, ctl, s))
                print("  ".join(rows[-1]) + ("  " + s["_stderr"][0] if s["_stderr"] else ""),
                      file=sys.stderr, flush=True)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(HEAD)]
    print("  ".join(h.rjust(w) for h, w in zip(HEAD, widths, strict=True)))
    for r in rows:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
