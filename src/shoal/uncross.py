"""The uncrossing pass after TOLC (``tolc-uncross``, docs/design.md §5).

The paper (Lemma 2, Alg. 1 line 13) claims TOLC's legs never cross; under docs/design.md's reading
they do (about 1 pair per 10-vehicle run, 13 per 55, hundreds of thousands at 10 000).  Any
crossing pair can be swapped to a pair that is strictly better in (summed length, then summed
squared length) — see :mod:`shoal.geometry` for the crossing definition and why — so
repeating "while two legs cross, swap their goals" ends, with zero crossings and a total
never longer than TOLC's.

Vectorised in rounds over a *pool* of known crossing pairs:

1. detect every crossing pair once (grid index);
2. swap a set of pairwise disjoint pool pairs at once, largest gain first (a pair is taken
   when it is the best remaining pair of both its legs; repeated a few times);
3. drop from the pool the pairs touching a swapped leg and add the crossing pairs of the
   swapped legs in their new geometry (their neighbourhoods only).

Invariant: every crossing pair is in the pool (a pair of untouched legs keeps its geometry;
a pair with a swapped leg is re-detected), so an empty pool means no crossing is left.  Ties
in the gains are broken by leg index, which callers make canonical (vehicles sorted by id);
gains are compared on a snapped grid so that a rotation of the input does not reorder them.
"""

from __future__ import annotations

import numpy as np

from .geometry import crossing_pairs, extent_eps, pair_gain
from .tolc import snap

#: rounds of "best for both legs" selection per swap round
SELECT_ROUNDS = 20


def disjoint_best(i: np.ndarray, j: np.ndarray, rank: np.ndarray, n: int) -> np.ndarray:
    """Indices of pairwise disjoint pairs among ``(i[k], j[k])``, best ``rank`` (0) first.

    A pair is taken when it has the lowest rank among the remaining pairs of both its legs;
    the global best is always taken, so at least one pair is returned for a non-empty input."""
    avail = np.ones(len(i), dtype=bool)
    used = np.zeros(n, dtype=bool)
    chosen = []
    big = len(rank)
    for _ in range(SELECT_ROUNDS):
        k = np.flatnonzero(avail)
        if len(k) == 0:
            break
        best = np.full(n, big, dtype=np.int64)
        np.minimum.at(best, i[k], rank[k])
        np.minimum.at(best, j[k], rank[k])
        take = k[(best[i[k]] == rank[k]) & (best[j[k]] == rank[k])]
        chosen.append(take)
        used[i[take]] = used[j[take]] = True
        avail[k] = ~used[i[k]] & ~used[j[k]]
    return np.concatenate(chosen)


def _ranks(gain: np.ndarray, code: np.ndarray) -> np.ndarray:
    """0 = the most shortening pair; ties broken by the pair code ``i * n + j``."""
    order = np.lexsort((code, -gain))
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return rank


def uncross(starts: np.ndarray, slots: np.ndarray, perm: np.ndarray,
            max_rounds: int = 1_000_000) -> tuple[np.ndarray, int]:
    """Swap goals of crossing legs until none cross: returns (new perm, number of swaps).

    ``perm[i]`` is the slot (row of ``slots``) of vehicle ``i`` (row of ``starts``).  If
    ``max_rounds`` is exhausted (never seen; a guard against a tolerance pathology) the
    assignment so far is returned and the caller's crossing count shows what is left."""
    s = np.asarray(starts, dtype=float).reshape(-1, 2)
    f = np.asarray(slots, dtype=float).reshape(-1, 2)
    perm = np.array(perm, dtype=np.int64)
    n = len(s)
    eps = extent_eps(s, f)
    g = f[perm]

    def found(dirty):
        i, j = crossing_pairs(s, g, dirty, eps)
        return i, j, snap(pair_gain(s[i], g[i], s[j], g[j])[0], eps), i * n + j

    i, j, gain, code = found(None)
    swaps = 0
    for _ in range(max_rounds):
        if len(i) == 0:
            break
        pick = disjoint_best(i, j, _ranks(gain, code), n)
        a, b = i[pick], j[pick]
        perm[a], perm[b] = perm[b], perm[a]
        swaps += len(pick)
        g = f[perm]
        changed = np.zeros(n, dtype=bool)
        changed[a] = changed[b] = True
        keep = ~changed[i] & ~changed[j]
        new = found(changed)
        i, j, gain, code = (np.concatenate([old[keep], nw])
                            for old, nw in zip((i, j, gain, code), new, strict=True))
    return perm, swaps
