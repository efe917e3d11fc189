"""How many packets per second of wall time the acoustic channel model handles.

N senders at random positions in a square arena; every sender keeps its modem busy
(a new Tx as soon as the previous airtime is over: the worst case the bitrate allows),
broadcast or unicast.  The world loop is mimicked: submit, then poll, every dt.

    /work/venv/bin/python bench/channel.py [--sim-s 60] [--n 10 50 100]
"""

import argparse
import time

import numpy as np

from shoal.ids import BROADCAST, VehicleId, vehicle_ids
from shoal.rng import stream
from shoal.scenario import Channel
from shoal.world.channel import AcousticChannel


def run(n: int, mode: str, sim_s: float, dt: float = 0.05, side: float = 200.0) -> dict:
    cfg = Channel(loss=0.2, range_m=100.0)
    ch = AcousticChannel(cfg, stream(1, "channel"), vehicle_ids(n))
    rng = np.random.default_rng(0)
    pos = {VehicleId(i): tuple(rng.uniform(0, side, 2)) for i in range(1, n + 1)}
    air = ch.airtime(cfg.max_packet_bytes)
    next_tx = rng.uniform(0, air, n)
    payload = bytes(cfg.max_packet_bytes)
    delivered = 0
    t0 = time.perf_counter()
    for step in range(1, int(sim_s / dt) + 1):
        now = step * dt
        for k in np.flatnonzero(next_tx <= now):
            dst = BROADCAST if mode == "broadcast" else VehicleId(1 + (k + 1) % n)
            ch.submit(now, VehicleId(k + 1), dst, payload, pos)
            next_tx[k] += air
        delivered += len(ch.poll(now, pos))
    wall = time.perf_counter() - t0
    a = ch.accounting()
    return {"n": n, "mode": mode, "sim_s": sim_s, "wall_s": wall,
            "tx_per_s": a["transmissions"] / wall, "packets_per_s": a["packets_sent"] / wall,
            "deliveries_per_s": delivered / wall, "rtf": sim_s / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=60.0)
    ap.add_argument("--n", type=int, nargs="+", default=[10, 50, 100])
    args = ap.parse_args()
    print(f"{'N':>4} {'mode':>9} {'sim s':>6} {'wall s':>7} {'tx/s':>9} {'packets/s':>10} "
          f"{'deliv/s':>9} {'rtf':>8}")
    for n in args.n:
        for mode in ("broadcast", "unicast"):
            r = run(n, mode, args.sim_s)
            print(f"{r['n']:>4} {r['mode']:>9} {r['sim_s']:>6.0f} {r['wall_s']:>7.2f} "
                  f"{r['tx_per_s']:>9.0f} {r['packets_per_s']:>10.0f} "
                  f"{r['deliveries_per_s']:>9.0f} {r['rtf']:>8.1f}")


if __name__ == "__main__":
    main()
