"""The numpy stand-ins of shoal.graphs equal the scipy calls they replace in a vehicle
process, on random inputs on both sides of the dense / sparse switch."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from shoal import graphs


def random_graph(rng, n):
    m = int(rng.integers(0, 2 * n + 1))
    return rng.integers(0, n, m), rng.integers(0, n, m)


@pytest.mark.parametrize("seed", range(30))
def test_components_equal_scipy_labels(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60)) if seed < 25 else int(rng.integers(401, 600))
    src, dst = random_graph(rng, n)
    count, labels = graphs.components(n, src, dst)
    want_c, want = connected_components(
        sp.coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n)), directed=False)
    assert count == want_c and np.array_equal(labels, want)


@pytest.mark.parametrize("seed", range(20))
def test_pairs_within_equal_kd_tree_pairs(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 80)) if seed < 16 else 450
    p = rng.uniform(-5, 5, (n, 2))
    p[: n // 4] = np.round(p[: n // 4])  # exact distances on the radius too
    r = float(rng.choice([0.5, 1.0, 2.0]))
    got = graphs.pairs_within(p, r)
    want = cKDTree(p).query_pairs(r, output_type="ndarray") if n else np.zeros((0, 2), int)
    assert got.shape[1] == 2 and (got[:, 0] < got[:, 1]).all()
    assert {tuple(x) for x in got} == {tuple(x) for x in want}
    assert len(got) == len(want)


@pytest.mark.parametrize("seed", range(20))
def test_nearest_dist_equals_kd_tree_query(seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-3, 3, (int(rng.integers(1, 300)) if seed < 16 else 500, 2))
    q = rng.uniform(-4, 4, (int(rng.integers(1, 9000)), 2))
    np.testing.assert_allclose(graphs.nearest_dist(p, q, chunk=1000),
                               cKDTree(p).query(q)[0], rtol=1e-12, atol=1e-12)
    assert np.isinf(graphs.nearest_dist(np.zeros((0, 2)), q)).all()


@pytest.mark.parametrize("seed", range(20))
def test_null_space_equals_scipy(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 12))
    a = rng.uniform(0, 1, (k, k)) * (rng.random((k, k)) < 0.7)
    np.fill_diagonal(a, 0)
    lap = np.diag(a.sum(axis=1)) - a  # a Laplacian: rank k - (number of sinks' classes)
    got, want = graphs.null_space(lap.T), scipy.linalg.null_space(lap.T)
    assert got.shape == want.shape
    # same subspace (bases may differ by sign / rotation): projectors agree
    np.testing.assert_allclose(got @ got.T, want @ want.T, atol=1e-9)


def splu_lsq(n, anchor, src, dst, z, w):
    """The frame's former solve: sparse normal equations, splu."""
    m = len(src)
    b = sp.csr_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[np.arange(m), np.arange(m)],
                                                         np.r_[dst, src])), shape=(m, n))
    keep = np.flatnonzero(np.arange(n) != anchor)
    b = b[:, keep]
    bw = b.T.multiply(w).tocsc()
    p = np.zeros((n, 2))
    p[keep] = splu((bw @ b).tocsc()).solve(np.asarray(bw @ z))
    return p


@pytest.mark.parametrize("seed", range(12))
def test_weighted_lsq_equals_the_sparse_normal_equations(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60)) if seed < 10 else 130  # 130: the sparse path
    chain = np.arange(n - 1)  # connected: a path plus random edges
    src = np.r_[chain, rng.integers(0, n, 2 * n)]
    dst = np.r_[chain + 1, rng.integers(0, n, 2 * n)]
    ok = src != dst
    src, dst = src[ok], dst[ok]
    z = rng.normal(size=(len(src), 2)) * 3
    w = rng.uniform(0.05, 1.0, len(src))
    anchor = int(rng.integers(0, n))
    got = graphs.weighted_lsq(n, anchor, src, dst, z, w)
    assert np.all(got[anchor] == 0)
    np.testing.assert_allclose(got, splu_lsq(n, anchor, src, dst, z, w), rtol=1e-8,
                               atol=1e-8)
