"""The wedge: geometry of every slot against its parent, for several sizes and angles."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from shoal_examples.wedge import Wedge


def wedge(d_e=2.0, phi=25.0):
    return Wedge(SimpleNamespace(pattern=SimpleNamespace(d_e=d_e, phi_e_deg=phi)))


@pytest.mark.parametrize(("n", "d_e", "phi"), [(1, 2.0, 25.0), (2, 3.5, 30.0),
                                                (7, 2.5, 20.0), (12, 1.0, 60.0)])
def test_each_child_sits_d_e_behind_its_parent_at_phi(n, d_e, phi):
    s = wedge(d_e, phi).slots(n)
    assert s.xy.shape == (n, 2) and np.isfinite(s.xy).all()
    assert s.parent[0] is None and np.allclose(s.xy[0], 0.0)
    for o in range(1, n):
        p = s.parent[o]
        v = s.xy[p] - s.xy[o]  # child -> parent: forward and inwards
        assert math.hypot(*v) == pytest.approx(d_e)
        assert math.degrees(math.atan2(abs(v[0]), v[1])) == pytest.approx(phi)
        assert np.sign(s.xy[o, 0]) == (-1 if o % 2 else 1)  # odd ords left, even right


def test_the_arms_mirror_each_other_and_the_slots_are_distinct():
    s = wedge().slots(9)
    left, right = s.xy[1::2], s.xy[2::2]
    assert np.allclose(left[:, 0], -right[:, 0]) and np.allclose(left[:, 1], right[:, 1])
    d = np.hypot(*(s.xy[:, None] - s.xy[None]).transpose(2, 0, 1))
    assert d[~np.eye(9, dtype=bool)].min() > 0.5


def test_a_smaller_wedge_is_a_prefix_of_a_bigger_one():
    assert np.allclose(wedge().slots(10).xy[:6], wedge().slots(6).xy)


def test_no_slot_is_refused():
    with pytest.raises(ValueError):
        wedge().slots(0)
