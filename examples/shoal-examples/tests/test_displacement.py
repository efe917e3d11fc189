"""The displacement controller's decision: properties of the consensus law."""

import numpy as np
import pytest
from shoal_examples.displacement import GAIN, Displacement

from shoal.vehicle.loopctl import Sighting

EXPECTED = {1: (2.0, 0.0), 2: (0.0, 3.0), 3: (-4.0, -1.0)}


def sight(measured, obstacles=None):
    obstacles = np.zeros((0, 2)) if obstacles is None else obstacles
    return Sighting(loop=1, own_ord=0, measured=measured, expected=EXPECTED,
                    obstacles=obstacles, eps_tr=0.1, d_e=2.0, hull_length=0.5)


def test_at_the_slot_it_stops():
    d = Displacement().decide(sight(dict(EXPECTED)))
    assert d.stop and d.error == pytest.approx(0.0) and np.allclose(d.step, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_off_by_a_translation_it_steps_gain_times_that_way(seed):
    """The vehicle is ``t`` short of its slot (every ``d_ij = d*_ij + t``): whatever the
    weights (they sum to 1) the step is ``GAIN t`` and the error ``|t|``."""
    t = np.random.default_rng(seed).uniform(-1, 1, 2)
    got = {o: tuple(np.asarray(v) + t) for o, v in EXPECTED.items()}
    d = Displacement().decide(sight(got))
    assert np.allclose(d.step, GAIN * t) and d.error == pytest.approx(float(np.hypot(*t)))
    assert not d.stop


def test_nearer_planned_neighbours_weigh_more():
    off = (0.6, 0.0)
    near = Displacement().decide(sight({**EXPECTED, 1: (2.0 + off[0], 0.0)}))
    far = Displacement().decide(sight({**EXPECTED, 3: (-4.0 + off[0], -1.0)}))
    assert near.step[0] > far.step[0] > 0


def test_an_obstacle_close_ahead_pushes_back():
    got = {o: tuple(np.asarray(v) + (0.5, 0.0)) for o, v in EXPECTED.items()}
    free = Displacement().decide(sight(got))
    held = Displacement().decide(sight(got, np.array([[0.3, 0.0]])))
    assert held.step[0] < free.step[0]
