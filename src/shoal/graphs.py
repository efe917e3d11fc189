"""Small numpy stand-ins for the few scipy calls a vehicle makes while it plans and moves.

Importing scipy (sparse, csgraph, spatial, linalg) costs a vehicle process about 40 MB of
resident memory (docs/scaling.md, "Vehicle process memory"), more than everything else it
imports; the graphs a vehicle handles are small (a swarm's perception graph, the obstacle
points of one camera frame).  These functions compute the same results with numpy for such
sizes, and hand over to scipy (imported only then) beyond ``DENSE_MAX`` nodes, where the
sparse algorithms matter (the in-process runner's 1000-vehicle swarms).

* :func:`components` = ``scipy.sparse.csgraph.connected_components(directed=False)``, the
  same labels (components numbered in the order of their lowest node);
* :func:`pairs_within` = ``scipy.spatial.cKDTree(p).query_pairs(r)`` (as an (k, 2) array
  of ``i < j``, in lexicographic order);
* :func:`null_space` = ``scipy.linalg.null_space`` (SVD, the same rank rule);
* :func:`weighted_lsq` = the frame's weighted least squares (``scipy.sparse.linalg.splu``
  of the normal equations), by an orthogonal factorisation up to ``LSQ_DENSE_MAX`` nodes.
"""

from __future__ import annotations

import numpy as np

#: up to this many nodes / points the dense numpy versions are used
DENSE_MAX = 400
#: up to this many nodes the weighted least squares is solved densely (numpy)
LSQ_DENSE_MAX = 120


def components(n: int, src, dst) -> tuple[int, np.ndarray]:
    """Connected components of the undirected graph on ``0..n-1`` with edges
    ``src[k] - dst[k]``: (count, label per node), labels 0.. in order of lowest node."""
    src = np.asarray(src, dtype=np.intp).reshape(-1)
    dst = np.asarray(dst, dtype=np.intp).reshape(-1)
    if n > DENSE_MAX:
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        adj = sp.coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
        count, labels = connected_components(adj, directed=False)
        return int(count), labels
    lab = np.arange(n)
    while True:  # min-label propagation along edges, then pointer jumping
        m = np.minimum(lab[src], lab[dst])
        new = lab.copy()
        np.minimum.at(new, src, m)
        np.minimum.at(new, dst, m)
        new = new[new]
        if np.array_equal(new, lab):
            break
        lab = new
    roots, labels = np.unique(lab, return_inverse=True)
    return len(roots), labels.astype(np.int32)


def pairs_within(p, r: float) -> np.ndarray:
    """Index pairs ``(i, j)``, ``i < j``, of points at most ``r`` apart, shape (k, 2)."""
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    if len(p) > DENSE_MAX:
        from scipy.spatial import cKDTree

        pairs = cKDTree(p).query_pairs(r, output_type="ndarray")
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs
    i, j = np.triu_indices(len(p), k=1)
    d = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
    keep = d <= r
    return np.stack([i[keep], j[keep]], axis=1).astype(np.intp)


def null_space(a: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the null space of ``a`` (columns), as scipy.linalg.null_space:
    full SVD, singular values above ``max(M, N) * eps * s_max`` count as rank."""
    a = np.asarray(a, dtype=float)
    u, s, vh = np.linalg.svd(a, full_matrices=True)
    m, n = a.shape
    tol = np.amax(s, initial=0.0) * max(m, n) * np.finfo(float).eps
    rank = int(np.sum(s > tol))
    return vh[rank:, :].T.conj()


def weighted_lsq(n: int, anchor: int, src: np.ndarray, dst: np.ndarray, z: np.ndarray,
                 w: np.ndarray) -> np.ndarray:
    """Weighted least squares of ``p[dst] - p[src] = z`` (one row per edge, weights ``w``)
    with ``p[anchor] = 0``; returns (n, 2).

    Up to ``LSQ_DENSE_MAX`` nodes: ``numpy.linalg.lstsq`` on ``sqrt(W) B`` (orthogonal
    factorisation: it keeps the digits of parts joined only by floored weights, where a
    dense LU of the normal equations loses them); beyond: the sparse normal equations
    ``B^T W B p = B^T W z`` factorised with ``scipy.sparse.linalg.splu``."""
    m = len(src)
    p = np.zeros((n, 2))
    keep = np.flatnonzero(np.arange(n) != anchor)
    if not len(keep):
        return p
    if n > LSQ_DENSE_MAX:
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        rows = np.concatenate([np.arange(m), np.arange(m)])
        b = sp.csr_matrix((np.concatenate([np.ones(m), -np.ones(m)]),
                           (rows, np.concatenate([dst, src]))), shape=(m, n))[:, keep]
        bw = b.T.multiply(w).tocsc()
        p[keep] = splu((bw @ b).tocsc()).solve(np.asarray(bw @ z))
        return p
    sw = np.sqrt(w)
    b = np.zeros((m, n))
    b[np.arange(m), dst] += sw
    b[np.arange(m), src] -= sw
    p[keep] = np.linalg.lstsq(b[:, keep], sw[:, None] * z, rcond=None)[0]
    return p


def nearest_dist(points, queries, chunk: int = 4096) -> np.ndarray:
    """Distance from each query to its nearest point, as ``cKDTree(points).query(q)[0]``
    (``inf`` if there are no points)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    q = np.asarray(queries, dtype=float).reshape(-1, 2)
    if not len(p):
        return np.full(len(q), np.inf)
    if len(p) > DENSE_MAX:
        from scipy.spatial import cKDTree

        return cKDTree(p).query(q)[0]
    out = np.empty(len(q))
    for k in range(0, len(q), chunk):
        d = q[k:k + chunk, None, :] - p[None, :, :]
        out[k:k + chunk] = np.sqrt(np.min(np.einsum("qpi,qpi->qp", d, d), axis=1))
    return out
