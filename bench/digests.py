"""In-process digests of the reference scenarios: the check that a refactor keeps behaviour.

    python bench/digests.py                      # print a table of digests
    python bench/digests.py --save bench/digests.json
    python bench/digests.py --check bench/digests.json   # exit 1 naming what changed
    python bench/digests.py --set strategy.profile=paper --check bench/digests-paper.json \
        --without-key scenario.strategy.share_pace --without-key scenario.strategy.commit \
        --without-key scenario.strategy.crossing --without-key scenario.strategy.blocked_slot

Each run is ``shoal run NAME --inproc --seed S`` in its own process; the digest
is the SHA-256 of its ``summary.json`` without the wall-clock keys
(:func:`shoal.launch.analysis.summary.without_wall_clock`, the output folder's name replaced), so two digests are equal exactly when the
runs are bit for bit the same.  ``--jobs`` runs that many at once (default 2: two cores).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from shoal.launch.analysis import summary as sm

CASES = [("paper-blender-6", 1), ("paper-blender-6", 2), ("paper-matlab-10", 1),
         ("paper-matlab-10", 3), ("open-water-10", 1), ("reef-10", 1), ("swarm-21", 1),
         ("paper-matlab-10", 2, "kill:3@40,restart:3@70,pause:5:20@50,loss:0.6:20@30"),
         ("reef-10", 4, "kill:1@30")]


def _faults(case) -> list[str]:
    """``--fault`` arguments of a case ``(name, seed[, "spec,spec"])`` (epoch changes, rejoin
    and repairs are only exercised under faults)."""
    return [a for f in case[2].split(",") for a in ("--fault", f)] if len(case) > 2 else []


def _key(case) -> str:
    return f"{case[0]}:{case[1]}" + (f"+{case[2]}" if len(case) > 2 else "")


def _drop(s: dict, dotted: str) -> None:
    """Remove key ``a.b.c`` from the summary, if present."""
    *path, last = dotted.split(".")
    for k in path:
        s = s.get(k) if isinstance(s, dict) else None
    if isinstance(s, dict):
        s.pop(last, None)


def digest(name: str, seed: int, sets: list[str], faults=(), without=()) -> tuple[str, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "shoal.launch.cli", "run", name, "--inproc",
                "--progress", "never", "--seed", str(seed), "--out", tmp]
        for kv in sets:
            argv += ["--set", kv]
        argv += list(faults)
        r = subprocess.run(argv, capture_output=True, text=True)
        try:
            s = json.loads((Path(tmp) / "summary.json").read_text())
        except (OSError, json.JSONDecodeError):
            return f"no-summary(exit {r.returncode})", {}
    s = sm.without_wall_clock(s)
    for k in without:
        _drop(s, k)
    text = json.dumps(s, sort_keys=True, separators=(",", ":")).replace(tmp, "OUT")
    return hashlib.sha256(text.encode()).hexdigest()[:16], s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="NAME:SEED cases (default: the reference set)")
    ap.add_argument("--save", type=Path)
    ap.add_argument("--check", type=Path)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--without-key", action="append", default=[], dest="without",
                    metavar="A.B.C", help="leave this summary key out of the digest (a switch "
                    "added since the digests were saved, e.g. scenario.strategy.commit)")
    a = ap.parse_args(argv)
    cases = [(n.split(":")[0], int(n.split(":")[1])) for n in a.names] or CASES
    with ThreadPoolExecutor(a.jobs) as pool:
        out = list(pool.map(lambda c: digest(c[0], c[1], a.sets, _faults(c), a.without), cases))
    got = {_key(c): d for c, (d, _) in zip(cases, out, strict=True)}
    want = json.loads(a.check.read_text()) if a.check else {}
    bad = 0
    print(f"{'case':<28} {'digest':<18} {'t_cvg':>7}  check")
    for (key, d), (_, s) in zip(got.items(), out, strict=True):
        mark = "" if not want else ("same" if want.get(key) == d else "CHANGED")
        bad += mark == "CHANGED"
        t = s.get("t_cvg_s")
        print(f"{key[:28]:<28} {d:<18} {t if t is not None else '-':>7}  {mark}")
    if a.save:
        a.save.write_text(json.dumps(got, indent=1) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
