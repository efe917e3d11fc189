"""The safety / accounting checks themselves: each catches the violation it is for
(mutants built by hand), and passes an honest record."""

from collections import Counter

from shoal import keys, wire
from shoal.launch.analysis import safety
from shoal.launch.analysis.state import RunState


def st(src, epoch, coord, digest, ord_, phase="transit", t=10.0, **kw):
    return wire.Status(src=src, t=t, phase=phase, epoch=epoch, coord=coord, digest=digest,
                       ord=ord_, **kw)


def honest():
    out = [st(v, 0, 0, "", None, phase="share") for v in (1, 2, 3)]
    out += [st(v, 0, 0, "aa", o) for v, o in ((1, 2), (2, 0), (3, 1))]
    out += [st(v, 1, 1, "bb", o) for v, o in ((1, 1), (2, 0))]  # vehicle 3 lost: rebuild
    return out


def test_honest_record_has_no_violation():
    r = safety.plan_checks(honest())
    assert r == {"epochs_planned": 2, "plan_violations": [], "slot_violations": []}


def test_two_digests_in_one_epoch_are_caught_but_not_across_coordinators():
    bad = honest() + [st(3, 1, 1, "cc", 2)]
    r = safety.plan_checks(bad)
    assert r["plan_violations"] == [{"epoch": 1, "coord": 1,
                                     "digests": {"bb": [1, 2], "cc": [3]}}]
    # the same number opened by another coordinator (two sides of a partition) is another
    # epoch: no violation
    assert safety.plan_checks(honest() + [st(3, 1, 3, "cc", 0)])["plan_violations"] == []
    # a digest announced while still sharing (not planned) is no plan
    assert safety.plan_checks(honest() + [st(3, 1, 1, "cc", None, phase="share")]
                              )["plan_violations"] == []


def test_two_holders_of_one_slot_are_caught():
    r = safety.plan_checks(honest() + [st(3, 1, 1, "bb", 0)])
    assert r["slot_violations"] == [{"epoch": 1, "coord": 1, "ord": 0, "vehicles": [2, 3]}]


def test_contacts_over_the_threshold_are_violations_rocks_are_not():
    rep = {"contacts": [{"a": 1, "b": 2, "max_speed": 0.31}, {"a": 1, "b": 0, "max_speed": 2.0},
                        {"a": 2, "b": 3, "max_speed": 0.29}]}
    r = safety.contact_checks(rep, limit=0.3)
    assert r["contact_violations"] == [{"a": 1, "b": 2, "max_speed": 0.31}]
    assert r["hull_contacts"] == 2 and r["max_hull_contact_speed"] == 0.31


def _bus(n_rx_extra=0, forged=False):
    tx = [wire.Tx(src=1, dst=0, seq=1, t=1.0, payload=b"hello"),
          wire.Tx(src=2, dst=0, seq=1, t=2.0, payload=b"world")]
    rx = [wire.Rx(dst=2, src=1, pid=0, t_sent=1.0, t=2.0, payload=b"hello"),
          wire.Rx(dst=3, src=1, pid=0, t_sent=1.0, t=2.0, payload=b"hello"),
          wire.Rx(dst=1, src=2, pid=1, t_sent=2.0, t=3.0, payload=b"world"),
          wire.Rx(dst=1, src=2, pid=1, t_sent=2.0, t=3.5, payload=b"world")]  # a copy
    if forged:
        rx.append(wire.Rx(dst=3, src=2, pid=1, t_sent=2.0, t=3.0, payload=b"forged"))
    status = [wire.Status(src=1, t=9.0, phase="arrived", counters={"rx_hb": 2 + n_rx_extra}),
              wire.Status(src=2, t=9.0, phase="arrived", counters={"rx_drop_crc": 1})]
    return {"tx": tx, "rx": rx, "status": status, "event": [], "raw": Counter()}


WORLD = {"traffic": {"packets_sent": 5, "packets_delivered": 3,
                     "packets_dropped": {"loss": 2}, "duplicates": 1, "in_flight": 0}}


def test_accounting_is_exact_on_an_honest_record():
    acc = safety.accounting(_bus(), WORLD)
    assert acc["ok"] and acc["lost"] == 0 and acc["unexpected"] == 0
    assert acc["rx_unique"] == 3 and acc["rx_copies"] == 1


def test_accounting_catches_forged_packets_over_counting_and_leaks():
    acc = safety.accounting(_bus(forged=True), WORLD)
    assert acc["unexpected"] == 1 and not acc["ok"]
    acc = safety.accounting(_bus(n_rx_extra=1), WORLD)
    assert acc["vehicle_excess"] == {1: 1} and not acc["ok"]
    leaky = {"traffic": dict(WORLD["traffic"], packets_dropped={"loss": 1})}
    acc = safety.accounting(_bus(), leaky)
    assert acc["unaccounted"] == 1 and acc["lost"] == 1 and not acc["ok"]


def test_a_spoofed_status_does_not_speak_for_another_vehicle():
    state = RunState("r", 3)
    state.feed(keys.agent("r", 2, "status"), wire.Status(src=3, t=1.0, phase="arrived"))
    state.feed(keys.agent("r", 3, "status"), wire.Status(src=3, t=1.0, phase="scan"))
    assert state.dropped["status_spoofed"] == 1
    assert state.vehicles[3].latest.phase == "scan" and 2 not in state.vehicles


def test_a_vanished_vehicle_must_report_again_before_completion():
    state = RunState("r", 2)
    for who in ("agent/1", "agent/2"):
        state.liveliness(keys.alive("r", who), True)
    for v in (1, 2):
        state.feed(keys.agent("r", v, "status"), wire.Status(
            src=v, t=5.0, phase="arrived", members=(1, 2)))
    assert state.complete()
    state.liveliness(keys.alive("r", "agent/2"), False)   # killed ...
    state.liveliness(keys.alive("r", "agent/2"), True)    # ... and restarted
    assert not state.complete()  # its latest Status is the dead incarnation's
    state.feed(keys.agent("r", 2, "status"), wire.Status(src=2, t=6.0, phase="scan"))
    assert not state.complete()
    state.feed(keys.agent("r", 2, "status"), wire.Status(
        src=2, t=9.0, phase="arrived", members=(1, 2)))
    assert state.complete()
