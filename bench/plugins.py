"""The example plugins (examples/shoal-examples) through in-process runs: a table.

    python bench/plugins.py [--jobs 2]

Each row is ``shoal run SCENARIO --inproc --seed S --set ...``; t_cvg is sim time (the
figures do not depend on the machine); the error is Table 1's max relative distance error
for the pyramid and the max slot error after a rigid fit for another pattern.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

WEDGE = "pattern.kind=wedge"
DISP = "strategy.controller=displacement"
CASES = [("paper-blender-6", s, (WEDGE,), ()) for s in range(1, 6)] + \
    [("paper-blender-6", s, (DISP,), ()) for s in range(1, 6)] + \
    [("paper-matlab-10", s, (WEDGE, DISP), ()) for s in range(1, 4)] + \
    [("paper-matlab-10", 1, (WEDGE, DISP), ("kill:3@60",))]


def one(case) -> dict:
    name, seed, sets, faults = case
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "shoal.launch.cli", "run", name, "--inproc", "--seed",
                str(seed), "--progress", "never", "--no-record", "--out", tmp]
        for kv in sets:
            argv += ["--set", kv]
        for f in faults:
            argv += ["--fault", f]
        r = subprocess.run(argv, capture_output=True, text=True)
        try:
            s = json.loads((Path(tmp) / "summary.json").read_text())
        except (OSError, ValueError):
            return {"exit": r.returncode}
    m = s["metrics"]
    err = (f"fit max {m['fit_slot_error_max_m']:.2f} m" if "fit_slot_error_max_m" in m
           else f"max d {100 * m['max_rel_distance_error']:.1f} %"
           if m.get("max_rel_distance_error") is not None else "-")
    return {"exit": r.returncode, "converged": s["converged"], "t_cvg": s["t_cvg_s"],
            "err": err}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(one, CASES))
    print(f"{'scenario':<16} {'seed':>4}  {'plugins':<28} {'fault':<10} {'exit':>4} "
          f"{'t_cvg':>7}  error")
    for (name, seed, sets, faults), r in zip(CASES, rows, strict=True):
        plug = "+".join(kv.split("=")[1] for kv in sets)
        t = r.get("t_cvg")
        print(f"{name:<16} {seed:>4}  {plug:<28} {','.join(faults) or '-':<10} "
              f"{r['exit']:>4} {t if t is not None else '-':>7}  {r.get('err', '-')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
