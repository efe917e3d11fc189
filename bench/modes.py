"""In-process vs real processes: the same seed, the same result, at what speed (docs/sync.md).

    python bench/modes.py                                   # the issue's matrix (long)
    python bench/modes.py paper-blender-6 --seeds 1 2 --modes inproc max max+hog

One ``shoal run`` at a time, outputs in ``runs/modes/<scenario>-<seed>-<mode>``.  Modes:
``inproc``; ``rtf20`` and ``max`` (processes, ``--rtf 20`` / ``--rtf max``); ``max+hog``
(``--rtf max`` while two busy loops occupy both cores).  Columns: converged, t_cvg, the
Table-1 maxima, |t_cvg / t_cvg(inproc) - 1|, whether the summary is identical to the
in-process one (without the wall-clock and mode keys), the achieved rtf, what limited it
(world.json ``sync.limited_by``: world, rtf cap, vehicles, recorder; and the vehicle that
was waited for most), the wall seconds and the exit code.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from shoal.launch.analysis.summary import without_wall_clock

SCENARIOS = ("paper-blender-6", "paper-matlab-10", "reef-10", "swarm-21", "swarm-55")
MODES = ("inproc", "rtf20", "max", "max+hog")
DIFFER = ("mode", "rtf_target")


def run(name: str, seed: int, mode: str, out: Path) -> dict:
    argv = [sys.executable, "-m", "shoal.launch.cli", "run", name, "--seed", str(seed),
            "--out", str(out), "--progress", "never"]
    argv += ["--inproc"] if mode == "inproc" else ["--rtf", "20" if mode == "rtf20" else "max"]
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                             start_new_session=True) for _ in range(2 if "hog" in mode else 0)]
    try:
        r = subprocess.run(argv, capture_output=True, text=True)
    finally:
        for h in hogs:
            os.killpg(h.pid, signal.SIGKILL)
            h.wait()
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        s = {}
    s["_exit"] = r.returncode
    return s


def comparable(s: dict) -> dict:
    out = without_wall_clock(s)
    for k in DIFFER:
        out.pop(k, None)
    out.get("scenario", {}).get("run", {}).pop("rtf", None)
    return out


def limiter(s: dict) -> str:
    sync = (s.get("world") or {}).get("sync") or {}
    top = sync.get("limited_by") or "-"
    waits = {k: v for k, v in (sync.get("limits_s") or {}).items() if k.startswith("vehicle")}
    if top == "vehicles" and waits:
        top += f" ({max(waits, key=waits.get)})"
    return top


def fmt(x, spec="{:.1f}"):
    return "-" if x is None else spec.format(x)


def row(name: str, seed: int, mode: str, s: dict, ref: dict | None) -> list[str]:
    m = s.get("metrics", {})
    t, t0 = s.get("t_cvg_s"), (ref or {}).get("t_cvg_s")
    diff = abs(t / t0 - 1) if t and t0 else None
    same = "-" if ref is None or mode == "inproc" else \
        ("yes" if comparable(s) == comparable(ref) else "no")
    return [name, str(seed), mode, "yes" if s.get("converged") else "no", fmt(t),
            fmt(m.get("max_rel_distance_error"), "{:.1%}"),
            fmt(m.get("max_rel_angle_error"), "{:.1%}"), fmt(diff, "{:.1%}"), same,
            fmt(s.get("rtf_achieved")), limiter(s) if mode != "inproc" else "-",
            fmt(s.get("wall_s")), str(s["_exit"])]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--out", default="runs/modes")
    a = p.parse_args()
    head = ["scenario", "seed", "mode", "conv", "t_cvg", "max d err", "max phi err",
            "|t/t_in - 1|", "identical", "rtf", "limited by", "wall s", "exit"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name in a.scenarios:
        for seed in a.seeds:
            ref = None
            for mode in a.modes:
                s = run(name, seed, mode, Path(a.out) / f"{name}-{seed}-{mode}")
                ref = s if mode == "inproc" else ref
                print("| " + " | ".join(row(name, seed, mode, s, ref)) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
