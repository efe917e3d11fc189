"""Benchmark: the World alone (no Zenoh), running flat out, with scripted vehicles.

Each vehicle repeats a 10 s cycle (phase-shifted by its id): at the start it queues a full
24-frame scan (24 ``Frame`` requests, served one per ``frame_interval_s`` while a
``TurnTo`` sweeps it through 150 deg); 5 s later it ``Go``es 1.5 m along a random heading.
With ``--tx`` each vehicle also broadcasts a 40-byte acoustic heartbeat per cycle (the
channel model's cost, engineer C1's, is then included).  Vehicles are spawned at a constant density (about
one per 20 m^2, so a camera sees a few neighbours) with one rock per ten vehicles.

Prints the achieved real-time factor (sim seconds per wall second of the world's own work:
``World.handle`` of the encoded inputs + ``World.step``; the scripted vehicles' time is not
counted) for each N, and the same with the outputs msgpack-encoded as the Zenoh adapter
would.  One core, one process; each cell is the best of ``--repeat`` runs because the
machine is shared.

    /work/venv/bin/python bench/world.py [--sizes 10 50 200] [--sim-s 60] [--tx] [--repeat 3]
                                         [--profile N]
"""

import argparse
import cProfile
import math
import os
import pstats
import time

import numpy as np

from shoal import scenario, wire
from shoal.world.sim import World

TARGETS = {10: 200.0, 200: 20.0}


def make(n: int, seed: int = 1) -> scenario.Scenario:
    half = math.sqrt(20.0 * n) / 2
    rng = np.random.default_rng(seed)
    rocks = "".join(
        f"[[obstacles]]\ncircle = {{ center = [{x:.2f}, {y:.2f}], radius = 0.8 }}\n"
        for x, y in rng.uniform(-half, half, size=(max(1, n // 10), 2)))
    return scenario.loads(f"""
name = "bench-{n}"
seed = {seed}
[swarm]
count = {n}
spawn = {{ area = [[{-half:.2f}, {-half:.2f}], [{half:.2f}, {half:.2f}]], min_separation = 1.5 }}
{rocks}
""")


class Script:
    """The scripted vehicles: what they send at each step (encoded, as on the bus)."""

    def __init__(self, n: int, dt: float, tx: bool = False, seed: int = 0):
        self.n, self.dt, self.tx = n, dt, tx
        self.rng = np.random.default_rng(seed)
        self.offset = {v: (v * 0.37) % 10.0 for v in range(1, n + 1)}
        self.seq = dict.fromkeys(range(1, n + 1), 0)

    def _cmd(self, v, t, action):
        self.seq[v] += 1
        return wire.encode(wire.Cmd(src=v, seq=self.seq[v], t=t, action=action))

    def inputs(self, t: float, headings: np.ndarray):
        out = []
        for v in range(1, self.n + 1):
            phase = (t - self.offset[v]) % 10.0
            if phase < self.dt - 1e-9:
                out.append((v, "cmd", self._cmd(v, t, wire.TurnTo(
                    heading_deg=float(headings[v - 1] + 150.0) % 360.0))))
                out += [(v, "cmd", self._cmd(v, t, wire.Frame())) for _ in range(24)]
                if self.tx:
                        out.append((v, "tx", wire.encode(wire.Tx(
                        src=v, dst=0, seq=self.seq[v], t=t, payload=bytes(40)))))
            elif 5.0 <= phase < 5.0 + self.dt - 1e-9:
                h = float(self.rng.uniform(0.0, 360.0))
                out.append((v, "cmd", self._cmd(v, t, wire.Go(distance_m=1.5, heading_deg=h))))
        return out


def run(n: int, sim_s: float, encode: bool, tx: bool = False) -> dict:
    w = World(make(n), "bench")
    script = Script(n, w.s.world.dt, tx)
    msgs = 0
    wall = 0.0   # only the world's own work: handle + step (+ encoding the outputs)
    clock = time.perf_counter
    while w.t < sim_s - 1e-9:
        inputs = script.inputs(w.t, np.degrees(w.physics.angle))   # the vehicles' work
        t0 = clock()
        for vid, kind, data in inputs:
            w.handle(vid, kind, data)
        out = w.step()
        if encode:
            for _, m in out:
                wire.encode(m)
        wall += clock() - t0
        msgs += len(out)
    rep = w.report()
    return {"n": n, "sim_s": w.t, "wall_s": wall, "rtf": w.t / wall, "msgs": msgs,
            "frames": rep["camera"]["frames"], "detections": rep["camera"]["detections"],
            "packets": rep["traffic"]["packets_sent"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 200])
    ap.add_argument("--sim-s", type=float, default=60.0)
    ap.add_argument("--tx", action="store_true", help="vehicles also broadcast heartbeats")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per cell; the best is reported (the machine is shared)")
    ap.add_argument("--profile", type=int, default=0, help="profile one run of this N")
    args = ap.parse_args()
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(run, args.profile, args.sim_s, False, args.tx)
        pstats.Stats(prof).sort_stats("cumulative").print_stats(30)
        return 0
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
          f"(shared machine: compare quiet runs only)")
    print(f"{'N':>5} {'sim s':>7} {'wall s':>8} {'rtf':>8} {'rtf+enc':>8} {'target':>7} "
          f"{'frames':>7} {'detect':>7} {'msgs':>8}")
    for n in args.sizes:
        a = max((run(n, args.sim_s, False, args.tx) for _ in range(args.repeat)),
                key=lambda r: r["rtf"])
        b = max((run(n, args.sim_s, True, args.tx) for _ in range(args.repeat)),
                key=lambda r: r["rtf"])
        target = TARGETS.get(n)
        tgt = f"{target:.0f}x" if target else "-"
        print(f"{n:>5} {a['sim_s']:>7.1f} {a['wall_s']:>8.2f} {a['rtf']:>7.1f}x {b['rtf']:>7.1f}x "
              f"{tgt:>7} {a['frames']:>7} {a['detections']:>7} {a['msgs']:>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
