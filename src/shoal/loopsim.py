"""Alg. 2's loop for one vehicle against a fixed neighbourhood, with the paper's noise model.

A test and bench harness for :mod:`shoal.adwcc` and :mod:`shoal.consensus` (both expose the
same ``update``): the neighbours sit still at their slots, the vehicle perceives them every
loop, computes a step and moves by it.  Noise as the paper's MATLAB runs (and the
scenario's ``noise.image = "paper"``, ``noise.move = "paper"``): each perceived range is off
by up to ``+-img_frac d_e`` and each bearing by up to ``+-img_frac phi_e`` (uniform);
each move's length is off by up to ``+-move_frac`` of the commanded length.  Pure: the
caller passes the generator.  Not used by the runtime (the vehicle drives ``update`` from
its own state machine).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from shoal.adwcc import Update


@dataclass(frozen=True, eq=False)
class LoopRun:
    """How one run of loops ended: ``loops`` updates computed (the last one may be the stop),
    ``residual`` = true distance from the slot at the end, ``path`` (loops+1, 2) positions."""

    loops: int
    stopped: bool
    final: np.ndarray
    residual: float
    path: np.ndarray


def neighbours_within(slots: np.ndarray, own_ord: int, radius: float) -> list[int]:
    """Ords of the slots within ``radius`` of slot ``own_ord`` (itself excluded)."""
    d = np.hypot(*(np.asarray(slots, float) - slots[own_ord]).T)
    return [int(o) for o in np.flatnonzero(d <= radius) if o != own_ord]


def perceive(rel: np.ndarray, rng: np.random.Generator | None, img_frac: float, d_e: float,
             phi_e_deg: float) -> np.ndarray:
    """Relative vectors (k, 2) as a camera with the paper's delta_img reports them."""
    rel = np.asarray(rel, dtype=float).reshape(-1, 2)
    if rng is None or img_frac == 0.0 or not len(rel):
        return rel.copy()
    rho = np.hypot(rel[:, 0], rel[:, 1]) + rng.uniform(-img_frac, img_frac, len(rel)) * d_e
    th = np.arctan2(rel[:, 1], rel[:, 0]) + np.radians(
        rng.uniform(-img_frac, img_frac, len(rel)) * phi_e_deg)
    return np.column_stack([rho * np.cos(th), rho * np.sin(th)])


def simulate(controller: Callable[..., Update], own_ord: int, start, slots: np.ndarray,
             neighbours: Sequence[int], *, rng: np.random.Generator | None = None,
             img_frac: float = 0.0, move_frac: float = 0.0, d_e: float = 1.0,
             phi_e_deg: float = 30.0, max_loops: int = 200,
             obstacles: np.ndarray | None = None, **kwargs) -> LoopRun:
    """Run ``controller`` (``adwcc.update`` or ``consensus.update``) until it stops or
    ``max_loops`` updates; ``kwargs`` go to the controller (``r``, ``eps_tr``, ...).
    ``obstacles`` are world points (m, 2), perceived exactly."""
    slots = np.asarray(slots, dtype=float)
    nb = [int(o) for o in neighbours]
    expected = {o: tuple(slots[o] - slots[own_ord]) for o in nb}
    obs = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, float).reshape(-1, 2)
    p = np.asarray(start, dtype=float).reshape(2).copy()
    path = [p.copy()]
    e_hat = None
    stopped = False
    loops = 0
    while loops < max_loops:
        loops += 1
        seen = perceive(slots[nb] - p, rng, img_frac, d_e, phi_e_deg)
        measured = {o: tuple(v) for o, v in zip(nb, seen, strict=True)}
        u = controller(own_ord, measured, expected, obs - p, e_hat, **kwargs)
        if u.stop:
            stopped = True
            break
        scale = 1.0 + (rng.uniform(-move_frac, move_frac) if rng is not None and move_frac else 0.0)
        p = p + u.step * scale
        path.append(p.copy())
        e_hat = u.step
    residual = float(math.hypot(*(p - slots[own_ord])))
    return LoopRun(loops=loops, stopped=stopped, final=p, residual=residual, path=np.array(path))
