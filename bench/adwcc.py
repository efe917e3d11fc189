"""ADWCC / consensus loops against fixed neighbours: loops and the true residual per stop rule.

    /work/venv/bin/python bench/adwcc.py [--seeds 200]

One vehicle per case, all its neighbours (within camera range) at their slots, the paper's
noise (delta_img, delta_move within +-10 %) or none; eps_tr = 0.05 d_e; max 200 loops.
Prints, per pattern x start distance x controller x beta reading x stop rule: the share of
runs that stopped, loops (median, p95) and the residual |p - slot| / d_e at the stop
(mean, p95, max).  docs/adwcc.md quotes this table.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from shoal import adwcc, consensus, loopsim
from shoal.pattern import make_pattern
from shoal.rng import stream

PATTERNS = [("matlab-10", 10, 2.5, 20.0), ("blender-6", 6, 3.5, 30.0)]
CONTROLLERS = [("adwcc", adwcc.update, "paper"), ("adwcc", adwcc.update, "cosine"),
               ("consensus", consensus.update, "-")]


def run_case(n, d_e, phi, start_de, ctl, mode, rule, noise, seeds, cam=7.0):
    slots = make_pattern("pyramid", d_e, phi).slots(n).xy
    loops, res, stopped = [], [], 0
    for seed in range(seeds):
        rng = stream(seed, "bench-adwcc", n)
        own = int(rng.integers(0, n))
        nb = loopsim.neighbours_within(slots, own, cam)
        ang = rng.uniform(0, 2 * math.pi)
        off = start_de * d_e * math.sqrt(rng.uniform(0.05, 1.0)) * np.array(
            [math.cos(ang), math.sin(ang)])
        kw = dict(beta_mode=mode) if mode != "-" else {}
        run = loopsim.simulate(ctl, own, slots[own] + off, slots, nb, rng=rng,
                               img_frac=noise, move_frac=noise, d_e=d_e, phi_e_deg=phi,
                               max_loops=200, r=0.55, eps_tr=0.05 * d_e, stop_rule=rule, **kw)
        loops.append(run.loops)
        res.append(run.residual / d_e)
        stopped += run.stopped
    return stopped / seeds, np.array(loops), np.array(res)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    args = ap.parse_args(argv)
    head = (f"{'pattern':10} {'start':>6} {'noise':>5} {'controller':10} {'beta':6} {'stop':7} "
            f"{'stopped':>7} {'loops50':>7} {'loops95':>7} {'res_mean':>8} {'res95':>6} "
            f"{'res_max':>7}")
    print(head)
    print("-" * len(head))
    for name, n, d_e, phi in PATTERNS:
        for start_de in (1.5, 4.0):
            for noise in (0.0, 0.1):
                for cname, ctl, mode in CONTROLLERS:
                    for rule in adwcc.STOP_RULES:
                        ok, lp, rs = run_case(n, d_e, phi, start_de, ctl, mode, rule, noise,
                                              args.seeds)
                        print(f"{name:10} {start_de:5.1f}d {noise:5.2f} {cname:10} {mode:6} "
                              f"{rule:7} {ok:7.0%} {np.median(lp):7.0f} "
                              f"{np.percentile(lp, 95):7.0f} {rs.mean():8.3f} "
                              f"{np.percentile(rs, 95):6.3f} {rs.max():7.3f}")
                        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
