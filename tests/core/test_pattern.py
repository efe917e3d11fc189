"""Pyramid pattern (docs/design.md §4): geometry of every parent/child link, ords, partial layers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal.pattern import Pyramid, layer_cells, make_pattern

D_E = st.floats(0.1, 50.0)
PHI = st.floats(1.0, 89.0)


def _links(slots):
    child = np.arange(1, len(slots))
    parent = np.array([slots.parent[c] for c in child], dtype=int)
    return child, parent, slots.xy[child] - slots.xy[parent]


@settings(max_examples=40, deadline=None)
@given(d_e=D_E, phi=PHI)
def test_every_child_sits_at_d_e_and_phi_e_from_its_parent(d_e, phi):
    pattern = make_pattern("pyramid", d_e, phi)
    for n in range(1, 61):
        slots = pattern.slots(n)
        assert slots.xy.shape == (n, 2) and len(slots.parent) == n
        assert slots.parent[0] is None and np.allclose(slots.xy[0], 0.0)
        _, _, v = _links(slots)
        assert np.allclose(np.hypot(v[:, 0], v[:, 1]), d_e, rtol=1e-12, atol=0)
        # angle off the parent's backward axis (0, -1)
        off = np.degrees(np.arccos(np.clip(-v[:, 1] / d_e, -1, 1)))
        assert np.allclose(off, phi, atol=1e-7)


@pytest.mark.parametrize("n", range(2, 61))
def test_parent_is_right_front_except_right_end_of_a_full_layer(n):
    slots = Pyramid(3.5, math.radians(30)).slots(n)
    layer, pos = layer_cells(n)
    child, parent, v = _links(slots)
    assert np.all(layer[parent] == layer[child] - 1)          # one layer ahead
    assert np.all(v[:, 1] < 0)                                # parent is in front (+y)
    right_end = pos[child] == layer[child] - 1
    assert np.all(v[right_end, 0] > 0)                        # parent at its left-front
    assert np.all(v[~right_end, 0] < 0)                       # parent at its right-front


@pytest.mark.parametrize("n", range(1, 61))
def test_ords_go_layer_by_layer_left_to_right_and_last_layer_is_central(n):
    slots = Pyramid(2.0, math.radians(40)).slots(n)
    layer, pos = layer_cells(n)
    # full layers hold l slots; only the last may be partial
    counts = np.bincount(layer)[1:]
    assert np.all(counts[:-1] == np.arange(1, len(counts)))
    assert 1 <= counts[-1] <= len(counts)
    y, x = slots.xy[:, 1], slots.xy[:, 0]
    assert np.all(np.diff(y) <= 1e-12)                       # top to bottom
    same_row = np.isclose(np.diff(y), 0.0)
    assert np.all(np.diff(x)[same_row] > 0)                   # left to right in a row
    last = layer == layer[-1]
    left_gap, right_gap = pos[last].min(), layer[-1] - 1 - pos[last].max()
    assert left_gap == right_gap or left_gap == right_gap - 1  # as central as the lattice allows
    assert len(np.unique(slots.xy.round(9), axis=0)) == n       # distinct slots


def test_full_pyramid_is_mirror_symmetric():
    for layers in range(1, 12):
        n = layers * (layers + 1) // 2
        xy = Pyramid(3.5, math.radians(30)).slots(n).xy
        mirrored = xy * [-1, 1]
        d = np.abs(xy[:, None, :] - mirrored[None, :, :]).max(axis=2).min(axis=1)
        assert d.max() < 1e-9


def test_layer_cells_large_n_is_consistent():
    layer, pos = layer_cells(100_000)
    assert np.all(np.diff(layer) >= 0) and np.all((pos >= 0) & (pos < layer))
    starts = np.flatnonzero(np.r_[True, np.diff(layer) > 0])
    assert np.array_equal(layer[starts], np.arange(1, len(starts) + 1))


@pytest.mark.parametrize("kind,d_e,phi,word", [
    ("square", 3.5, 30, "kind"), ("pyramid", 0.0, 30, "d_e"), ("pyramid", -1, 30, "d_e"),
    ("pyramid", 3.5, 0, "phi_e"), ("pyramid", 3.5, 90, "phi_e"),
    ("pyramid", float("nan"), 30, "d_e"), ("pyramid", 3.5, float("nan"), "phi_e"),
])
def test_bad_parameters_are_named(kind, d_e, phi, word):
    with pytest.raises(ValueError, match=word):
        make_pattern(kind, d_e, phi)


def test_zero_slots_is_an_error():
    with pytest.raises(ValueError, match="at least one"):
        Pyramid(3.5, 0.5).slots(0)
