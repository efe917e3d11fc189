"""ADWCC: the asynchronous discrete weighted consensus controller (eqs. 6-8, Alg. 2; docs/design.md §7).

One loop of vehicle ``i`` (Alg. 2 lines 4-10): from the measured relative vectors to the
neighbours it perceives (``d_ij = p_j - p_i``, compass-aligned frame) and the expected ones
from the plan (``d*_ij = slot_j - slot_i``), compute

    e_ij = d_ij - d*_ij                                   (relative distance vector error)
    e_i  = W_i C_i1 e_id + W_io C_i2 e_io                 (eq. 6)

and move by ``e_i``.  Readings taken here (docs/adwcc.md has the reasoning and figures):

* **Sign.**  ``e_ij = (p_j - slot_j) - (p_i - slot_i)``: with ``j`` at its slot it is exactly
  ``slot_i - p_i``, the move that puts ``i`` on its slot, so the step is ``+e_i``.
* **Weights (eq. 8).**  ``W_i`` are the neighbours' entries of ``pi``, the left null vector of
  ``L = Delta - A`` of the sub-digraph ``{i} U N_i`` (normalised to sum 1; ``pi_i`` is the
  vehicle's own share, its inertia).  Sub-digraph edges, default ``"star"``: ``i -> j`` for
  every perceived neighbour and ``j -> i`` back (Assumption 1: ``a_ij > 0`` implies
  ``a_ji > 0``), nothing between neighbours — ``i`` cannot know whether they see each other.
  Then ``pi_j / pi_i = a_ij / a_ji`` exactly.  ``"complete"`` (every pair, both ways) is
  selectable.
* **beta (eq. 7)** ``x / (x + e^(x-1))`` with ``x = |<e_ij, e_hat_i>|``.  ``"paper"``: ``x`` in
  metres as printed.  ``"cosine"``: ``x = |<e_ij / |e_ij|, e_hat_i>|`` (dimensionless).  The
  printed form peaks at ``x = 1 m`` and vanishes both near the slot and far from it (the
  step stalls beyond ~6 m); the cosine reading keeps the range [0, 0.5] and the role (damp
  neighbours whose error disagrees with the last direction) without a length scale.
* **alpha (eq. 7)** ``(d_io - 2r) / (2r)`` below ``2r``, else 0 (docs/design.md's reading of the
  garbled print), ``w_io = 1``; the obstacle term ``alpha d_io`` points away from it.
* **Stop.**  ``"paper"``: ``|e_i| < eps_tr`` (Alg. 2 line 8, on the damped step);
  ``"bounded"``: also the undamped error estimate below ``eps_tr``.  Both switches are
  policy objects (:mod:`shoal.policy`); the defaults here are the scenario's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from shoal import policy
from shoal.graphs import null_space  # numpy, as scipy.linalg.null_space (memory: graphs.py)

STOP_RULES = tuple(policy.STOP_RULES)  # shoal.policy.StopRule: "mean" is "bounded" here,
# plus the vehicle's mean over loops (StopRule.mean_stop; one update sees one loop only)
BETA_MODES = tuple(policy.BETAS)
EDGE_MODES = ("star", "complete")


def _rows(a, what: str) -> np.ndarray:
    """``a`` as a finite (k, 2) float array (empty input -> (0, 2)); ValueError otherwise."""
    arr = np.asarray(a, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what} must be (k, 2) vectors, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite")
    return arr


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Update:
    """One ADWCC (or consensus) loop's result; arrays are read-only.

    ``step``: the move ``e_i`` (compass-aligned frame).  ``error``: the weighted mean of the
    undamped ``e_ij`` — the estimate of the vector from the vehicle to its slot.  ``weights``,
    ``betas`` follow ``neighbours`` (sorted ords actually used); ``alphas`` follow the
    obstacle rows.  ``stop``: the selected stopping test passed.
    """

    step: np.ndarray
    error: np.ndarray
    weights: np.ndarray
    betas: np.ndarray
    alphas: np.ndarray
    stop: bool
    own_share: float = 1.0
    neighbours: tuple[int, ...] = ()
    obstacle_push: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(2)))

    def __post_init__(self):
        for name in ("step", "error", "weights", "betas", "alphas", "obstacle_push"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))


def _a(o_from: int, o_to: int, q: float, c: float) -> float:
    """a_ij of eq. 8: ``(ord_j - ord_i) q`` if ``ord_i < ord_j``, else ``C``."""
    return (o_to - o_from) * q if o_from < o_to else c


def link_weights(own_ord: int, neighbour_ords: Sequence[int], q: float, c: float,
                 *, edges: str = "star") -> tuple[float, np.ndarray]:
    """(own share ``pi_i``, neighbour shares ``pi_j`` in the given order), eq. 8.

    ``lim_{t->inf} e^{-L t} = 1 pi^T`` for the row Laplacian ``L = Delta - A`` (``Delta`` the
    out-degrees, ``D_i = sum_j a_ij``) of a strongly connected digraph, ``pi`` its left null
    vector; it is found by a null-space solve of ``L^T``, never by exponentiating.
    ``edges="star"`` (default): the vehicle's own edges ``i -> j`` and their reverses;
    ``"complete"``: all ordered pairs of ``{i} U N_i``.  Non-negative, sums to 1.
    """
    ords = [int(own_ord), *(int(o) for o in neighbour_ords)]
    if min(ords) < 0:
        raise ValueError(f"ords are non-negative, got {ords}")
    if len(set(ords)) != len(ords):
        raise ValueError(f"ords must be distinct and exclude the own ord {own_ord}: {ords}")
    if not (np.isfinite(q) and np.isfinite(c) and q > 0 and c > 0):
        raise ValueError(f"q and C must be positive and finite, got q={q}, C={c}")
    if edges not in EDGE_MODES:
        raise ValueError(f"edges must be one of {EDGE_MODES}, got {edges!r}")
    k = len(ords)
    if k == 1:
        return 1.0, np.zeros(0)
    a = np.zeros((k, k))
    pairs = ([(0, j) for j in range(1, k)] + [(j, 0) for j in range(1, k)]
             if edges == "star" else [(u, v) for u in range(k) for v in range(k) if u != v])
    for u, v in pairs:
        a[u, v] = _a(ords[u], ords[v], q, c)
    lap = np.diag(a.sum(axis=1)) - a
    basis = null_space(lap.T)
    pi = basis[:, 0] * np.sign(basis[:, 0].sum())
    pi = np.clip(pi, 0.0, None)
    pi /= pi.sum()
    return float(pi[0]), pi[1:]


def _beta_of(x: np.ndarray) -> np.ndarray:
    """``x / (x + e^(x-1))`` written as ``x e^(1-x) / (x e^(1-x) + 1)``: no overflow."""
    t = x * np.exp(1.0 - x)
    return t / (t + 1.0)


def _unit(v) -> np.ndarray | None:
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    if v.shape != (2,):
        raise ValueError(f"e_hat must be a 2-vector, got shape {v.shape}")
    n = float(np.hypot(*v))
    return v / n if n > 0 and np.isfinite(n) else None


def beta(e_ij: np.ndarray, e_hat: np.ndarray | None, *,
         mode: str | policy.Beta = policy.DEFAULT_BETA) -> np.ndarray:
    """beta_ij of eq. 7 for every row of ``e_ij`` (k, 2), in [0, 0.5].

    ``e_hat`` is the direction of the previous aggregate error (normalised here); ``None``
    (first loop) or zero uses the direction of the mean of ``e_ij``.  ``mode`` (a
    :class:`shoal.policy.Beta` or its name; default the scenario's, "cosine"): "paper":
    ``x = |<e_ij, e_hat>|`` in metres; "cosine": ``x = |cos angle(e_ij, e_hat)|``.
    """
    b = policy.beta(mode)
    e = _rows(e_ij, "e_ij")
    u = _unit(e_hat)
    if u is None:
        u = _unit(e.mean(axis=0)) if len(e) else None
    if u is None:
        return np.zeros(len(e))
    return _beta_of(b.x(e, u))


def alpha(d_io: np.ndarray, r: float) -> np.ndarray:
    """alpha_io of eq. 7 (docs/design.md reading): ``(d - 2r) / (2r)`` for ``d < 2r``, else 0; in [-1, 0]."""
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"r (vehicle length) must be positive, got {r}")
    d = np.abs(np.asarray(d_io, dtype=float))
    return np.where(d < 2 * r, (d - 2 * r) / (2 * r), 0.0)


def obstacle_term(obstacles: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(``W_io C_i2 e_io`` (2,), alphas): sum of ``alpha_io d_io`` with ``w_io = 1`` (eq. 6)."""
    obs = _rows(obstacles, "obstacles")
    al = alpha(np.hypot(obs[:, 0], obs[:, 1]), r)
    return al @ obs if len(obs) else np.zeros(2), al


def errors(measured: Mapping[int, tuple[float, float]], expected: Mapping[int, tuple[float, float]],
           own_ord: int) -> tuple[tuple[int, ...], np.ndarray]:
    """(sorted neighbour ords usable, e_ij rows): neighbours both measured and expected."""
    keys = tuple(sorted(int(o) for o in set(measured) & set(expected) if int(o) != int(own_ord)))
    if not keys:
        return keys, np.zeros((0, 2))
    return keys, (_rows([measured[o] for o in keys], "measured vectors")
                  - _rows([expected[o] for o in keys], "expected vectors"))


def stop_test(step: np.ndarray, error: np.ndarray, eps_tr: float,
              stop_rule: str | policy.StopRule, have_neighbours: bool) -> bool:
    """Alg. 2 line 8 (``"paper"``), or that and ``|error| < eps_tr`` (``"bounded"``, and
    the update's half of ``"mean"``): :meth:`shoal.policy.StopRule.test`.  Without a
    usable neighbour there is no estimate: never stop."""
    rule = policy.stop_rule(stop_rule)
    if not (np.isfinite(eps_tr) and eps_tr > 0):
        raise ValueError(f"eps_tr must be positive, got {eps_tr}")
    return rule.test(step, error, eps_tr, have_neighbours)


def update(own_ord: int, measured: Mapping[int, tuple[float, float]],
           expected: Mapping[int, tuple[float, float]], obstacles: np.ndarray,
           e_hat_prev: np.ndarray | None, *, r: float, q: float = 1.0, c: float = 1.0,
           eps_tr: float, stop_rule: str | policy.StopRule = policy.DEFAULT_STOP,
           beta_mode: str | policy.Beta = policy.DEFAULT_BETA, edges: str = "star") -> Update:
    """One ADWCC loop (eq. 6 with eqs. 7-8; Alg. 2 lines 7-9).

    ``measured``: neighbour ord -> ``d_ij`` (p_j - p_i, compass frame); ``expected``: ord ->
    ``d*_ij = slot_j - slot_i``; neighbours missing from either are ignored.  ``obstacles``
    (m, 2): vectors to obstacle points.  ``e_hat_prev``: the previous loop's ``step`` (its
    direction is used), ``None`` on the first loop.  ``stop_rule``, ``beta_mode``: the
    policies (:mod:`shoal.policy`) or their names; the defaults are the scenario's
    ("mean", "cosine").  Returns the step to move by.
    """
    keys, e = errors(measured, expected, own_ord)
    own, w = link_weights(own_ord, keys, q, c, edges=edges)
    err = (w @ e) / w.sum() if len(keys) else np.zeros(2)
    b = beta(e, e_hat_prev if _unit(e_hat_prev) is not None else err, mode=beta_mode)
    push, al = obstacle_term(obstacles, r)
    step = (w * b) @ e + push if len(keys) else push
    return Update(step=step, error=err, weights=w, betas=b, alphas=al,
                  stop=stop_test(step, err, eps_tr, stop_rule, bool(keys)),
                  own_share=own, neighbours=keys, obstacle_push=push)
