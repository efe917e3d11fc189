"""How a vehicle paces its heartbeats and fills its TDMA slot: ``strategy.share_pace``.

The sharing phase (Alg. 1 line 4 and the digest agreement, :mod:`shoal.vehicle.share`) ends
when every member has heard every table and knows that every member announced the same
digest; the digests travel in heartbeats only.  Two readings of "how often may a vehicle
send a heartbeat" (not a question the paper asks: its channel has no medium model):

* ``"duty"`` (profile ``paper``; shoal before #16): at most one heartbeat per ``HB_DUTY``
  medium costs of one (``TxQueue.cost``).  Under TDMA a packet costs a whole frame, so on
  a shared medium a heartbeat went out once per 2.6 frames (open-water-10: every 30 s) and
  the agreement took 5-8 frames after the last table.
* ``"slot"`` (profile ``shoal``): under a TDMA MAC a vehicle's slot is its own - a heartbeat
  there takes no airtime from anyone else, only from its own queue - so a heartbeat may go
  in every own slot (the gap is one frame), and a queued packet that still fits the rest
  of the slot goes ahead of a head packet that does not (:class:`SlotFill`: a heartbeat
  after a short table fragment, instead of waiting a frame).  With any other MAC the duty
  rule stays (there the medium cost is shared).

Pure: sizes and the scenario come in, no clock.
"""

from __future__ import annotations

from shoal import policy
from shoal.scenario import Scenario

from . import acoustic as ac
from . import hbtab
from .mac import NoMac, Tdma

#: heartbeats at most one per HB_DUTY medium costs of one under ``share_pace = "duty"`` (a
#: big swarm's heartbeat - 1000 vehicles: 389 bytes, 6.5 s at 500 bit/s - sent every few
#: seconds would take all of the modem's time and starve the tables, docs/scaling.md)
HB_DUTY = 2.5
#: how many queued packets behind a blocked head a slot fill looks at
FILL_LOOKAHEAD = 8


def slotted(sc: Scenario, mac: NoMac) -> bool:
    """True when ``share_pace = "slot"`` applies: the switch is on and the MAC is TDMA."""
    return policy.of(sc).slot_pace and isinstance(mac, Tdma)


def fresh_hb(sc: Scenario, mac: NoMac) -> bool:
    """``strategy.hb_content = "sent"`` applies (under TDMA only: there a queued heartbeat
    waits up to a frame for the own slot; with another MAC about one airtime)."""
    return policy.of(sc).hb_at_send and isinstance(mac, Tdma)


def pair_bytes(sc: Scenario, mac: NoMac) -> int:
    """The HBTAB packet size (``strategy.hb_tab = "one"``, under TDMA only: there a slot is
    one packet, and a heartbeat and a fragment apart took two slots - the NACKs and the
    repairs then went every other frame; docs/performance.md "#16, third round"): the
    channel's maximum packet, or 0 (off)."""
    return sc.channel.max_packet_bytes if policy.of(sc).hb_tab and isinstance(mac, Tdma) \
        else 0


def frag_bytes(sc: Scenario, mac: NoMac, nroster: int, nentries: int) -> int:
    """The largest table fragment to cut a table of ``nentries`` entries into, for a roster
    of ``nroster``.  Without ``pair_bytes``: the channel's maximum packet.  With it: the
    fewest fragments the maximum packet allows, each but the last of the even share
    (9 entries: 5 + 4, not 8 + 1), so that as many as possible fit an HBTAB beside an age-less heartbeat (6
    entries at 10 vehicles, 64 bytes) - more fragments than the fewest cost a slot each
    (bench/sharing.py, docs/performance.md "Third round").  A function of the scenario,
    the roster and the table, so every holder cuts a table the same way and a repair's
    fragments match the origin's."""
    top = sc.channel.max_packet_bytes
    if not pair_bytes(sc, mac):
        return top
    per = ac.entries_per_fragment(top)
    nfrag = max(1, -(-nentries // per))
    even = -(-max(nentries, 1) // nfrag)
    return top - (per - even) * hbtab.ENTRY_BYTES


def hb_gap(sc: Scenario, mac: NoMac, medium_cost: float, guard: float) -> float:
    """Least spacing of two heartbeats of one vehicle (s).  ``medium_cost``: what one
    heartbeat costs under the MAC (``TxQueue.cost``).  Under ``"slot"`` with TDMA: one
    frame less a hair, so the next own slot always qualifies."""
    if slotted(sc, mac):
        if fresh_hb(sc, mac):
            return 0.0  # built when sent: kept queued, so every own slot carries one
        return mac.frame * (1.0 - 1e-6)
    return HB_DUTY * guard * medium_cost


def hb_prio(slot_fill: bool, control: int, data: int) -> int:
    """The queue priority of a heartbeat: ``control`` (ahead of every table fragment) under
    the duty rule; under ``"slot"`` the fragments' own (first come, first served).  A
    heartbeat in every slot ahead of a fragment that does not fit beside it starves the
    tables (bench/sharing.py: no agreement in 900 s at N = 10); a heartbeat sent ahead only
    every other slot let a heartbeat and a short fragment overtake a full fragment for
    frames on end (a two-fragment table completed after 90 s)."""
    return data if slot_fill else control


def fill_pick(heap: list, live: dict, now: float, mac: NoMac, airtime) -> object | None:
    """The first live queued item (in queue order, at most ``FILL_LOOKAHEAD`` looked at
    behind the blocked head) that the MAC releases at ``now``; None if there is none.
    ``heap`` holds ``(prio, order, item)``, ``live`` maps order -> item still queued."""
    import heapq

    seen = 0
    for _, order, it in heapq.nsmallest(FILL_LOOKAHEAD + 1, heap)[1:]:
        if live.get(order) is not it:
            continue
        seen += 1
        if mac.release_at(now, airtime(len(it.payload))) <= now + 1e-9:
            return it
        if seen >= FILL_LOOKAHEAD:
            break
    return None


def may_commit(sc: Scenario, sharing, single_hop: bool = True) -> bool:
    """The gate to planning (``strategy.commit``): ``"agreed"`` (profile ``paper``) =
    :meth:`shoal.vehicle.share.Sharing.agreed`, every table held and every member known to
    have announced the same digest; ``"complete"`` (opt-in, with ``early_abandon =
    "return"``: without it reef-dense-21 did not converge; not the default: on the clutter
    bench a few more pairs out of bounds, docs/performance.md "#16, Third round") = every
    table held.
    The plans then spread over the sharing tail (swarm-21: 80-260 s after the scan); with
    a settle wait counted from the vehicle's own plan (``settle_wait = "own"``) early
    vehicles settled on neighbours that had not moved yet (swarm-21 seeds 1-3: 36-76 %
    distance errors), so "complete" goes with ``settle_wait = "heard"``
    (:mod:`shoal.vehicle.legclock`; docs/performance.md "#16").

    ``"complete"`` plans and moves as soon as this vehicle's set is complete - unless a
    member already announced another digest (a conflict known at completion: a restarted
    vehicle rejoining an epoch whose members planned long ago completes its set with its
    new table and hears their older digest; it must not plan, tests/faults) - and goes on
    announcing its digest and repairing others' tables while it moves; the plan is a pure
    function of the set (docs/protocol.md), so every vehicle that completes the same set
    plans the same.  Two sets differ only when an origin produced two versions (a restart
    within the epoch): the digests then differ, :func:`watch_conflict` sees it after the
    commit too and the coordinator opens a new epoch, which stops every vehicle, rescans and
    replans - the same recovery as before the commit, begun later.  An epoch may also end
    before the agreement for other reasons (a member declared lost, a joiner); a vehicle
    that moved on its early plan then goes back to where it scanned before the rescan
    (``strategy.early_abandon = "return"``, :mod:`shoal.vehicle.retrace`): rescanning from
    where it got to broke Assumption 1 on the shipped reef-dense-21 (the only edge between
    five members and the rest was lost, the next plan left them unplaced).  What it saves
    is the wait for the announcements (on one shared TDMA medium 2-5 frames, 25-60 s at
    N = 10).

    Only where every member is in acoustic range (``single_hop``: this vehicle heard each
    of them directly in this epoch, :meth:`shoal.vehicle.legclock.LegClock.single_hop`);
    otherwise the gate is the agreement.  In a multi-hop network the members that complete
    first are relays of the others' tables: moving off, they cut the chain, and the others
    - which never complete - declare them lost and split into epochs of their own (a
    7-vehicle line, 6 m range, 5 m apart: three epochs, tests/vehicle/test_swarm.py)."""
    if policy.of(sc).commit_complete and single_hop:
        return sharing.complete and not sharing.conflict()
    return sharing.agreed()


def watch_conflict(sc: Scenario) -> bool:
    """Whether a committed vehicle still checks its epoch's digests for a conflict (only
    when it may have committed before the agreement, ``strategy.commit = "complete"``)."""
    return policy.of(sc).commit_complete


def undo_early(sc: Scenario, sharing) -> bool:
    """Whether a plan made now is to be undone if its epoch ends before this vehicle sees
    the agreement (``strategy.early_abandon = "return"``, :mod:`shoal.vehicle.retrace`):
    the switch is on and the plan is made before the agreement."""
    return policy.of(sc).early_return and not sharing.agreed()
