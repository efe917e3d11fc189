"""Shared helpers for the launcher tests: a synthetic run (bus messages of a finished swarm)."""

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal import keys, wire

RUN = "synthetic-1"
SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def pyramid_xy(n: int, d_e: float, phi_e_deg: float) -> tuple[np.ndarray, list]:
    """Independent pyramid (docs/design.md §4) for the synthetic run: slots and parent ords."""
    phi = math.radians(phi_e_deg)
    xy, parent = [], []
    layer = 1
    while len(xy) < n:
        m = min(layer, n - len(xy))
        k0 = (layer - m) // 2
        for k in range(k0, k0 + m):
            xy.append(((2 * k - (layer - 1)) * d_e * math.sin(phi), -(layer - 1) * d_e * math.cos(phi)))
        layer += 1
    for o, (x, y) in enumerate(xy):
        if o == 0:
            parent.append(None)
            continue
        # the parent is the slot of the previous layer at d_e, phi_e: right-front (x + s)
        # for all but the right end, left-front for the right end
        s, c = d_e * math.sin(phi), d_e * math.cos(phi)
        cands = [j for j, (px, py) in enumerate(xy[:o]) if abs(py - (y + c)) < 1e-9]
        right = [j for j in cands if abs(xy[j][0] - (x + s)) < 1e-9]
        left = [j for j in cands if abs(xy[j][0] - (x - s)) < 1e-9]
        parent.append(right[0] if right else left[0])
    return np.array(xy), parent


def rot(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


class Synthetic:
    """A finished 6-vehicle run: statuses, truth, clock, as (key, msg) pairs in time order."""

    def __init__(self, n=6, d_e=3.5, phi_e_deg=30.0, axis_deg=100.0, seed=0, noise=0.2):
        rng = np.random.default_rng(seed)
        self.n, self.d_e, self.phi_e_deg, self.axis_deg = n, d_e, phi_e_deg, axis_deg
        pat, self.parent = pyramid_xy(n, d_e, phi_e_deg)
        # pattern +y along axis_deg: rotate pattern frame by (axis_deg - 90)
        r = rot(axis_deg - 90.0)
        centre = np.array([2.0, -1.0])
        slots_world = (pat - pat.mean(0)) @ r.T + centre
        self.ids = list(range(1, n + 1))
        perm = rng.permutation(n)  # ord of vehicle i = perm[i-1]
        self.ord_of = {v: int(perm[v - 1]) for v in self.ids}
        self.start = {v: (*map(float, slots_world[self.ord_of[v]] + rng.uniform(-6, 6, 2)),
                          float(rng.uniform(0, 360))) for v in self.ids}
        self.final = {v: (*map(float, slots_world[self.ord_of[v]] + rng.uniform(-noise, noise, 2)),
                          float(rng.uniform(0, 360))) for v in self.ids}
        anchor = np.array(self.start[1][:2])
        self.slot_world = {v: slots_world[self.ord_of[v]] for v in self.ids}
        self.slot_common = {v: tuple(map(float, self.slot_world[v] - anchor)) for v in self.ids}
        self.arrive_t = {v: 60.0 + 3 * v for v in self.ids}
        self.msgs = self._messages()

    def _messages(self):
        out = []
        t_end = max(self.arrive_t.values()) + 5
        members = tuple(self.ids)
        for v in self.ids:
            for t, phase in ((0.0, "scan"), (10.0, "share"), (20.0, "transit")):
                out.append((t, keys.agent(RUN, v, "status"), wire.Status(
                    src=v, t=t, phase=phase, epoch=0, members=members if t >= 20 else (),
                    ord=self.ord_of[v] if t >= 20 else None,
                    slot=self.slot_common[v] if t >= 20 else None,
                    axis_deg=self.axis_deg if t >= 20 else None, lag_ms=1.0 + v)))
            if v == 1:
                out.append((40.0, keys.agent(RUN, v, "status"), wire.Status(
                    src=v, t=40.0, phase="adwcc", epoch=0, members=members,
                    ord=self.ord_of[v], slot=self.slot_common[v], axis_deg=self.axis_deg,
                    hampered=True, loops=2, escapes=1, lag_ms=5.0)))
            out.append((self.arrive_t[v], keys.agent(RUN, v, "status"), wire.Status(
                src=v, t=self.arrive_t[v], phase="arrived", epoch=0, members=members,
                ord=self.ord_of[v], slot=self.slot_common[v], axis_deg=self.axis_deg,
                hampered=(v == 1), escapes=1 if v == 1 else 0, lag_ms=2.0)))
        for t in np.arange(0.0, t_end + 1e-9, 0.5):
            poses = []
            for v in self.ids:
                f = min(1.0, max(0.0, (t - 20.0) / (self.arrive_t[v] - 20.0)))
                s, e = np.array(self.start[v][:2]), np.array(self.final[v][:2])
                p = s + f * (e - s)
                h = self.start[v][2] if f < 1 else self.final[v][2]
                poses.append(wire.Pose(id=v, x=float(p[0]), y=float(p[1]), heading_deg=h))
            out.append((float(t), keys.world(RUN, "truth"), wire.Truth(t=float(t), poses=tuple(poses))))
            out.append((float(t), keys.world(RUN, "clock"), wire.Clock(t=float(t), step=int(t * 20), rtf=20.0)))
        out.sort(key=lambda x: x[0])
        return [(k, m) for _, k, m in out]

    def state(self):
        from shoal.launch.analysis.state import RunState

        st = RunState(RUN, self.n)
        for who in ["world"] + [f"agent/{v}" for v in self.ids]:
            st.liveliness(keys.alive(RUN, who), True)
        for k, m in self.msgs:
            st.feed(k, m)
        return st

    def world_report(self):
        return {"traffic": {"packets_sent": 100, "packets_delivered": 80,
                            "packets_dropped": {"loss": 18, "range": 2}, "bytes_sent": 3200,
                            "transmissions": 20}, "rtf_achieved": 19.5}


@pytest.fixture
def synthetic():
    return Synthetic


def proc_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie (read from /proc, no psutil)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def procs_in_session(sid: int) -> list[int]:
    """Every live pid whose session id is ``sid`` (a /proc scan)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            fields = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(d))
    return out


@pytest.fixture
def procscan():
    """/proc helpers: ``procscan.alive(pid)``, ``procscan.in_session(sid)``."""
    from types import SimpleNamespace

    return SimpleNamespace(alive=proc_alive, in_session=procs_in_session)


@pytest.fixture
def shoal_cmd():
    return SHOAL
