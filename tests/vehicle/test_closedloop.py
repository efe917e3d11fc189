"""Closed-loop transit (#16, second round; ``strategy.transit = "closed"``;
shoal.vehicle.closedloop): the leg's end corrected by members seen settled on the way."""

from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from shoal import wire
from shoal.vehicle.closedloop import FIX_MIN, LegFix
from shoal.vehicle.legclock import LegClock
from shoal.vehicle.primitives import Move

SLOTS = {1: (0.0, 0.0), 2: (3.5, 0.0), 3: (0.0, 3.5), 4: (-3.5, 0.0), 5: (0.0, -3.5)}


def ctx_at(true_pos, drift, settled):
    """Vehicle 1 truly at ``true_pos``, its dead reckoning off by ``drift``; members in
    ``settled`` heard arrived (at their slots)."""
    clock = LegClock()
    clock.settled.update(settled)
    sc = SimpleNamespace(pattern=SimpleNamespace(d_e=3.5),
                         strategy=SimpleNamespace(eps_tr_frac=0.05))
    pos = np.asarray(true_pos, dtype=float) + drift
    return SimpleNamespace(me=1, plan=SimpleNamespace(slot=SLOTS), sc=sc, peers=clock,
                           position=lambda: pos.copy(), slot=np.zeros(2), log=[],
                           watch=lambda h, d: None)


def frame_from(true_pos, ids, noise=None):
    dets = []
    for j in ids:
        r = np.asarray(SLOTS[j]) - true_pos + (0.0 if noise is None else noise[j])
        dets.append(wire.Detection(j, float(r[0]), float(r[1])))
    return wire.CameraFrame(seq=1, t_taken=0.0, heading_deg=0.0, ok=True,
                            neighbours=tuple(dets))


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
       st.tuples(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9)),
       st.permutations([2, 3, 4, 5]))
def test_settled_members_seen_give_back_the_drift_in_any_order(true_pos, drift, order):
    """Exact sightings of settled members: the end-of-leg move lands on the slot whatever
    the drift (within the outlier gate) and whatever order they are seen in; members not
    heard arrived, and the own id, are not used."""
    drift = np.asarray(drift)
    if np.hypot(*drift) > 0.3 * 3.5:
        drift = drift / np.hypot(*drift) * 0.3 * 3.5 * 0.99
    ctx = ctx_at(true_pos, drift, settled={2, 3, 4})
    fix = LegFix(ctx)
    for j in order:
        fix.see(frame_from(np.asarray(true_pos), [j, 1]))
    assert sorted(fix.offsets) == [2, 3, 4]
    goal = ctx.slot - ctx.position() + fix.correction()
    np.testing.assert_allclose(goal, -np.asarray(true_pos), atol=1e-9)  # slot - true position


def test_one_misread_member_does_not_move_the_fix_and_nothing_seen_means_no_move():
    true, drift = np.array([0.3, -0.2]), np.array([0.25, 0.1])
    ctx = ctx_at(true, drift, settled={2, 3, 4, 5})
    fix = LegFix(ctx)
    fix.see(frame_from(true, [2, 3, 4, 5], noise={2: 0.0, 3: 0.0, 4: 0.0, 5: np.array([0.5, 0.5])}))
    np.testing.assert_allclose(fix.correction(), drift, atol=1e-9)  # median of 4, one off
    assert list(LegFix(ctx).finish()) == []  # nobody seen: dead reckoning stands
    # truly nearer the slot than FIX_MIN x eps_tr, the dead reckoning far off: no move
    on = np.array([0.9 * FIX_MIN * 0.05 * 3.5, 0.0])
    small = ctx_at(on, np.array([0.3, 0.2]), settled={2})
    f = LegFix(small)
    f.see(frame_from(on, [2]))
    assert list(f.finish()) == []
    # off by more: one Move, to the slot
    big = ctx_at(true, drift, settled={2})
    g = LegFix(big)
    g.see(frame_from(true, [2]))
    (move,) = list(g.finish())
    assert isinstance(move, Move)
    np.testing.assert_allclose(move.distance_m, np.hypot(*true), atol=1e-9)
