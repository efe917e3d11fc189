"""RunState: the completion rule, t_cvg, phase accounting, liveliness."""

import pytest

from shoal import keys, wire
from shoal.launch.analysis.state import RunState

RUN = "st-1"


def status(v, t, phase, epoch=0, members=(1, 2, 3), **kw):
    return keys.agent(RUN, v, "status"), wire.Status(src=v, t=t, phase=phase, epoch=epoch,
                                                     members=members, **kw)


def state_with(live=(1, 2, 3)):
    st = RunState(RUN, 3)
    for v in live:
        st.liveliness(keys.alive(RUN, f"agent/{v}"), True)
    return st


def test_complete_only_when_every_live_member_arrived_in_one_epoch():
    st = state_with()
    for v in (1, 2):
        st.feed(*status(v, 10.0 + v, "arrived"))
    st.feed(*status(3, 5.0, "transit"))
    assert not st.complete()
    st.feed(*status(3, 20.0, "arrived"))
    assert st.complete()
    assert st.t_cvg() == 20.0


def test_epoch_mismatch_and_member_mismatch_are_not_complete():
    st = state_with()
    st.feed(*status(1, 1.0, "arrived", epoch=1))
    st.feed(*status(2, 1.0, "arrived", epoch=0))
    st.feed(*status(3, 1.0, "arrived", epoch=1))
    assert not st.complete()
    st.feed(*status(2, 2.0, "arrived", epoch=1, members=(1, 2)))  # 3 is live but not a member
    st.feed(*status(1, 2.0, "arrived", epoch=1, members=(1, 2)))
    st.feed(*status(3, 2.0, "arrived", epoch=1, members=(1, 2)))
    assert not st.complete()


def test_a_vanished_vehicle_no_longer_blocks_completion():
    st = state_with()
    for v in (1, 2):
        st.feed(*status(v, 3.0, "arrived", epoch=1, members=(1, 2)))
    st.feed(*status(3, 1.0, "transit", epoch=0))
    assert not st.complete()
    st.liveliness(keys.alive(RUN, "agent/3"), False)
    assert st.live_agents() == {1, 2}
    assert st.complete()


def test_nothing_live_is_not_complete():
    assert not RunState(RUN, 3).complete()


def test_phase_durations_partition_the_run():
    st = state_with()
    st.feed(*status(1, 0.0, "scan"))
    st.feed(*status(1, 4.0, "scan"))  # repeated phase: no new segment
    st.feed(*status(1, 10.0, "share"))
    st.feed(*status(1, 25.0, "transit"))
    st.feed(*status(1, 40.0, "arrived"))
    d = st.phase_durations(50.0)[1]
    assert d == {"scan": 10.0, "share": 15.0, "transit": 15.0, "arrived": 10.0}
    assert sum(d.values()) == pytest.approx(50.0)
    assert st.phase_counts() == {"arrived": 1}


def test_truth_tracks_clock_and_lags():
    st = RunState(RUN, 2, track_dt=0.5)
    for k in range(11):
        t = 0.1 * k * 2
        st.feed(keys.world(RUN, "truth"), wire.Truth(t=t, poses=(
            wire.Pose(id=1, x=t, y=0.0, heading_deg=0.0), wire.Pose(id=2, x=0.0, y=-t, heading_deg=90.0))))
    st.feed(keys.world(RUN, "clock"), wire.Clock(t=2.5, step=50, rtf=20.0))
    assert st.t == 2.5 and st.initial == {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 90.0)}
    tr = st.track_array(1)
    assert (tr[1:, 0] - tr[:-1, 0] >= 0.5 - 1e-9).all()  # downsampled to >= track_dt
    assert st.position_at(2, 1.05) == (0.0, -tr[tr[:, 0] <= 1.05][-1, 0])
    st.feed(*status(1, 1.0, "scan", lag_ms=3.0))
    st.feed(*status(2, 1.0, "scan", lag_ms=0.0))  # 0 = not measured: ignored
    assert st.lags().tolist() == [3.0]
    assert st.senders == {1: 1, 2: 1}


def test_liveliness_keys_of_another_run_are_ignored():
    st = RunState(RUN, 1)
    st.liveliness(keys.alive("other", "agent/1"), True)
    st.liveliness(keys.alive(RUN, "world"), True)
    assert st.alive == {"world"} and st.live_agents() == set()
