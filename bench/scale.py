"""How far shoal scales on this machine: multi-process runs and in-process runs.

    python bench/scale.py                        # both tables, default sizes
    python bench/scale.py --multi 6 10 --inproc  # only these multi-process sizes, no in-process
    python bench/scale.py --inproc-sizes 100 500 1000 --inproc-sim 20 --mem-gb 8

**Multi-process** (``shoal run``, real router + world + one process per vehicle): for each
N a scenario (6 paper-blender-6, 10 paper-matlab-10, 21 swarm-21, 55 swarm-55, other N
swarm-55 rescaled with :func:`shoal.launch.experiments.scaling.scaled`) at its target real-time factor
(``--rtf`` overrides; targets 50x up to 10 vehicles, 5x for 55, in between 20x / 10x) and
``--max-sim`` s of sim time.  Columns: achieved rtf (sim s / wall s between start and
stop) twice: as the world achieved it (world.json: its own sim seconds over its own wall
seconds) and as the launcher saw it (summary.json: the last sim time its recorder had
received; lower when the recorder falls behind the bus), wall s of the whole command, vehicle-process RSS (VmRSS from
/proc/<pid>/status, sampled every 0.5 s: mean over vehicles of each one's peak, and the
largest; and the proportional set size PSS from smaps_rollup, which shares the library pages
among the processes that map them: the memory one more vehicle really costs), how many
vehicle processes mapped scipy (/proc/<pid>/maps: none should), the world's peak RSS, total CPU s (launcher + children, summary.json cpu_s) and
CPU per sim second, reaction lag p95, converged / t_cvg.

**In-process** (``shoal run --inproc``'s :class:`~shoal.launch.inproc.runner.InprocRun`, no
recording), each N in a child process limited to ``--mem-gb`` of address space and
``--inproc-wall`` s: sim seconds reached, wall s, rtf, peak RSS, events handled by the
vehicles (deliveries + timers), the phase counts reached, and with ``--profile`` (the
default; about 2x slower, so ``--no-profile`` for the rtf) the three functions with the
most own time (cProfile) so a slow size says why.
``--stub`` sizes run again with vehicles that never act (idle hulls): the runner and the
world alone, the ceiling the vehicles' code is measured against.  The
scenario is paper-matlab-10 rescaled to N at ``--density`` times its density.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_RTF = {6: 50.0, 10: 50.0, 21: 20.0, 36: 10.0, 55: 5.0}
SHIPPED = {6: "paper-blender-6", 10: "paper-matlab-10", 21: "swarm-21", 55: "swarm-55"}


def proc_mb(pid: int, path: str, field: str) -> float | None:
    """A kB field of /proc/<pid>/<path> in MB (None if the process is gone)."""
    try:
        for line in Path(f"/proc/{pid}/{path}").read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError):
        return None
    return None


def maps_scipy(pid: int) -> bool | None:
    """Has the process mapped any of scipy's libraries (None if it is gone)?"""
    try:
        return "/scipy/" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return None


def rss_mb(pid: int) -> float | None:
    return proc_mb(pid, "status", "VmRSS:")


def pss_mb(pid: int) -> float | None:
    """Proportional set size: shared library pages divided among the processes using them."""
    return proc_mb(pid, "smaps_rollup", "Pss:")


def scenario_for(n: int, tmp: Path) -> str:
    if n in SHIPPED:
        return SHIPPED[n]
    from shoal import scenario as sc
    from shoal.launch.experiments import scaling
    from shoal.launch.inputs import scenarios

    base, _ = scenarios.load("swarm-55")
    path = tmp / f"scaled-{n}.json"
    path.write_text(json.dumps(sc.to_dict(scaling.scaled(base, n))))
    return str(path)


def multi(n: int, rtf: float, max_sim: float, out: Path) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="shoal-bench-"))
    argv = [sys.executable, "-m", "shoal.launch.cli", "run", scenario_for(n, tmp), "--out",
            str(out), "--progress", "never", "--rtf", str(rtf),
            "--set", f"run.max_sim_s={max_sim}"]
    t0 = time.monotonic()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peaks: dict[int, float] = {}
    pss: dict[int, float] = {}
    names: dict[int, str] = {}
    scipy_in: dict[int, bool] = {}
    while p.poll() is None:
        try:
            for c in json.loads((out / "pids.json").read_text()):
                names[int(c["pid"])] = c["name"]
        except (OSError, ValueError, KeyError, TypeError):
            pass
        for pid in names:
            r, q = rss_mb(pid), pss_mb(pid)
            if r is not None:
                peaks[pid] = max(peaks.get(pid, 0.0), r)
            if q is not None:
                pss[pid] = max(pss.get(pid, 0.0), q)
            m = maps_scipy(pid)
            if m is not None:
                scipy_in[pid] = scipy_in.get(pid, False) or m
        time.sleep(0.5)
    wall = time.monotonic() - t0
    err = p.stderr.read().strip().splitlines()[-1:] if p.stderr else []
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        s = {}
    try:
        w = json.loads((out / "world.json").read_text())
    except (OSError, ValueError):
        w = {}
    agents = [v for pid, v in peaks.items() if names[pid].startswith("agent-")]
    agents_pss = [v for pid, v in pss.items() if names[pid].startswith("agent-")]
    world = [v for pid, v in peaks.items() if names[pid] == "world"]
    cpu = s.get("cpu_s") or {}
    cpu_total = (cpu.get("launcher") or 0.0) + (cpu.get("children") or 0.0)
    t_end = s.get("t_end_s") or 0.0
    return {"N": n, "rtf_target": rtf, "rtf": s.get("rtf_achieved"),
            "rtf_world": w.get("rtf_achieved"), "sim_world": w.get("sim_s"), "wall_s": wall,
            "rss_vehicle_mean": sum(agents) / len(agents) if agents else None,
            "rss_vehicle_max": max(agents) if agents else None,
            "pss_vehicle_mean": sum(agents_pss) / len(agents_pss) if agents_pss else None,
            "scipy_vehicles": sum(v for pid, v in scipy_in.items()
                                  if names[pid].startswith("agent-")),
            "rss_world": max(world) if world else None, "cpu_s": cpu_total,
            "cpu_per_sim_s": cpu_total / t_end if t_end else None, "sim_s": t_end,
            "lag_p95_ms": (s.get("reaction_lag_ms") or {}).get("p95"),
            "converged": s.get("converged"), "t_cvg_s": s.get("t_cvg_s"), "exit": p.returncode,
            "error": err[0] if err and p.returncode not in (0, 3) else ""}


INPROC_CHILD = r"""
import cProfile, json, pstats, resource, sys, time
mem_gb, n, sim, wall_cap = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
density, stub, profile = float(sys.argv[5]), sys.argv[6] == "stub", sys.argv[7] == "profile"
resource.setrlimit(resource.RLIMIT_AS, (int(mem_gb * 2**30),) * 2)
from shoal import scenario as sc
from shoal.launch.inproc import runner as inproc
from shoal.launch.experiments import scaling
from shoal.launch.inputs import scenarios
base, _ = scenarios.load("paper-matlab-10")
d = sc.to_dict(scaling.scaled(base, n, density)); d["run"]["max_sim_s"] = sim
t0 = time.perf_counter()
r = inproc.InprocRun(sc.from_dict(d), "bench", None, record=False)
if stub:  # the runner and the world alone: vehicles that never act (idle hulls)
    class Idle:
        def handle(self, event, now):
            return []
    for a in r.adapters.values():
        a.vehicle = Idle()
t_init = time.perf_counter() - t0
prof = cProfile.Profile()
res = {"N": n, "init_s": t_init, "sim_s": 0.0, "wall_s": 0.0, "error": ""}
def report():
    top = []
    if profile:
        st = pstats.Stats(prof)
        top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:3]
    res.update(sim_s=r.world.t, rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               phases=dict(r.state.phase_counts()), handled=r.handled,
               top=[f"{k[0].rsplit('/', 2)[-1]}:{k[2]} {v[2]:.1f}s" for k, v in top])
    res["rtf"] = res["sim_s"] / res["wall_s"] if res["wall_s"] else None
    print(json.dumps(res), flush=True)
t1 = time.perf_counter()
try:
    if profile:
        prof.enable()
    while r.world.t < sim - 1e-9 and time.perf_counter() - t1 < wall_cap:
        r.step()
    prof.disable()
except MemoryError:
    prof.disable()
    res["error"] = f"out of memory (> {mem_gb:g} GB) at t={r.world.t:.1f} s"
res["wall_s"] = time.perf_counter() - t1
report()
"""


def inproc(n: int, sim: float, wall_cap: float, mem_gb: float, density: float,
           stub: bool = False, profile: bool = True) -> dict:
    p = subprocess.run([sys.executable, "-c", INPROC_CHILD, str(mem_gb), str(n), str(sim),
                        str(wall_cap), str(density), "stub" if stub else "real",
                        "profile" if profile else "plain"],
                       capture_output=True, text=True,
                       timeout=wall_cap + 600)
    last = [x for x in p.stdout.splitlines() if x.startswith("{")]
    if not last:
        return {"N": n, "error": (p.stderr.strip().splitlines() or ["no output"])[-1][:160]}
    return json.loads(last[-1])


def fmt(x, spec="{:.1f}"):
    return "-" if x is None else spec.format(x)


def table(head: list[str], rows: list[list[str]]) -> str:
    w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    out = ["  ".join(h.rjust(w[i]) for i, h in enumerate(head))]
    out += ["  ".join(c.rjust(w[i]) for i, c in enumerate(r)) for r in rows]
    return "\n".join(out)


def main() -> int:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--multi", nargs="*", type=int, default=[6, 10, 21, 36, 55])
    a.add_argument("--rtf", type=float, default=None, help="one rtf for every size")
    a.add_argument("--max-sim", type=float, default=300.0, help="sim s per multi-process run")
    a.add_argument("--inproc", action=argparse.BooleanOptionalAction, default=True)
    a.add_argument("--inproc-sizes", nargs="*", type=int, default=[100, 500, 1000])
    a.add_argument("--inproc-sim", type=float, default=20.0)
    a.add_argument("--inproc-wall", type=float, default=600.0)
    a.add_argument("--mem-gb", type=float, default=8.0)
    a.add_argument("--density", type=float, default=2.0,
                   help="in-process: vehicles per m^2 relative to paper-matlab-10 (default 2:"
                        " at the paper's density 1000 random vehicles break Assumption 1)")
    a.add_argument("--stub", nargs="*", type=int, default=[1000],
                   help="in-process sizes also run with idle stub vehicles (runner + world "
                        "alone)")
    a.add_argument("--profile", action=argparse.BooleanOptionalAction, default=True,
                   help="in-process: run under cProfile (top functions; slows the run by"
                        " about 2x: use --no-profile for the rtf)")
    a.add_argument("--out", default="runs/bench-scale")
    args = a.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.multi:
        rows = []
        for n in args.multi:
            rtf = args.rtf or TARGET_RTF.get(n, 10.0)
            r = multi(n, rtf, args.max_sim, Path(args.out) / f"multi-{n}")
            rows.append([str(n), fmt(r["rtf_target"], "{:.0f}x"), fmt(r["rtf_world"], "{:.1f}x"),
                         fmt(r["rtf"], "{:.1f}x"), fmt(r["wall_s"]), fmt(r["sim_world"]),
                         fmt(r["sim_s"]), fmt(r["rss_vehicle_mean"]),
                         fmt(r["rss_vehicle_max"]), fmt(r["pss_vehicle_mean"]),
                         str(r["scipy_vehicles"]),
                         fmt(r["rss_world"]), fmt(r["cpu_s"]),
                         fmt(r["cpu_per_sim_s"], "{:.3f}"), fmt(r["lag_p95_ms"]),
                         "yes" if r["converged"] else "no", fmt(r["t_cvg_s"]),
                         str(r["exit"]), r["error"][:40]])
            print(f"  multi N={n} done", file=sys.stderr, flush=True)
        print("\nmulti-process (shoal run)")
        print(table(["N", "target", "rtf world", "rtf seen", "wall s", "sim world",
                     "sim seen", "RSS/veh MB", "RSS max",
                     "PSS/veh MB", "scipy in", "world MB", "CPU s", "CPU/sim s", "lag p95 ms", "conv", "t_cvg",
                     "exit", "error"], rows))
    if args.inproc and (args.inproc_sizes or args.stub):
        rows = []
        sizes = [(n, False) for n in args.inproc_sizes] + [(n, True) for n in args.stub]
        for n, stub in sizes:
            r = inproc(n, args.inproc_sim, args.inproc_wall, args.mem_gb, args.density, stub,
                       args.profile)
            rows.append([f"{n}{' stub' if stub else ''}", fmt(r.get("init_s")), fmt(r.get("sim_s")), fmt(r.get("wall_s")),
                         fmt(r.get("rtf"), "{:.2f}x"), fmt(r.get("rss_mb"), "{:.0f}"),
                         fmt(r.get("handled"), "{:.0f}"),
                         " ".join(f"{k} {v}" for k, v in (r.get("phases") or {}).items()),
                         "; ".join(r.get("top") or []), r.get("error", "")])
            print(f"  inproc N={n} done", file=sys.stderr, flush=True)
        print(f"\nin-process (InprocRun, no recording, density x{args.density:g}, "
              f"{'under cProfile' if args.profile else 'no profiler'}, "
              f"<= {args.inproc_sim:g} sim s, "
              f"<= {args.inproc_wall:g} wall s, <= {args.mem_gb:g} GB)")
        print(table(["N", "init s", "sim s", "wall s", "rtf", "RSS MB", "events", "phases",
                     "top functions by own time", "error"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
