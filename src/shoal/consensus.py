"""The paper's baseline, "the discrete consensus algorithm" (Section "The pyramid building in
Blender", Fig. 8B, Table 1; docs/design.md §8), with the same interface as :func:`shoal.adwcc.update`.

The paper does not print it; this is the textbook uniform-weight discrete consensus step
over ``{i} U N_i`` (every member, the vehicle included, has share ``1 / (k + 1)``):

    e_i = sum_j 1/(k+1) e_ij + W_io C_i2 e_io

i.e. no spectral weights (eq. 8) and no beta damping (``C_i1 = I``); the obstacle term is
ADWCC's (alpha of eq. 7, ``w_io = 1``) so both controllers avoid obstacles alike.  ``gain``
(default 1, the plain algorithm) scales the neighbour term if a damped baseline is wanted.
The stopping rules are ADWCC's.  When a stop ends a vehicle's loops is the vehicle's
business (``strategy.consensus_stop``, :func:`shoal.vehicle.motion.hold`: formation-wide
by default, docs/vehicle.md).  How the two compare is measured in docs/adwcc.md.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from shoal import policy
from shoal.adwcc import Update, errors, obstacle_term, stop_test


def uniform_weights(k: int) -> tuple[float, np.ndarray]:
    """(own share, neighbour shares) = (1/(k+1), [1/(k+1)] * k)."""
    if k < 0:
        raise ValueError(f"neighbour count must be >= 0, got {k}")
    return 1.0 / (k + 1), np.full(k, 1.0 / (k + 1))


def update(own_ord: int, measured: Mapping[int, tuple[float, float]],
           expected: Mapping[int, tuple[float, float]], obstacles: np.ndarray,
           e_hat_prev: np.ndarray | None, *, r: float, eps_tr: float,
           stop_rule: str | policy.StopRule = policy.DEFAULT_STOP, gain: float = 1.0,
           **_) -> Update:
    """One uniform-weight consensus loop; extra keywords (``q``, ``c``, ...) are ignored."""
    if not (np.isfinite(gain) and 0 < gain <= 1):
        raise ValueError(f"gain must lie in (0, 1], got {gain}")
    keys, e = errors(measured, expected, own_ord)
    own, w = uniform_weights(len(keys))
    err = e.mean(axis=0) if len(keys) else np.zeros(2)
    push, al = obstacle_term(obstacles, r)
    step = gain * (w @ e) + push if len(keys) else push
    return Update(step=step, error=err, weights=w, betas=np.full(len(keys), gain), alphas=al,
                  stop=stop_test(step, err, eps_tr, stop_rule, bool(keys)),
                  own_share=own, neighbours=keys, obstacle_push=push)
