"""The world's side of the sim-time barrier (conservative synchronisation, docs/sync.md).

Pure bookkeeping, no zenoh and no clock: ``world/process.py`` feeds it what arrives and
asks it whether the world may take its next step.  The model, shared with the in-process
runner (``shoal.launch.inproc``):

* world step ``j`` brings vehicle ``v`` a *batch*: its Senses and Rx of that step; the
  world then sends ``Step(j)`` (counts of everything sent so far) when the batch is not
  empty or a timer of ``v`` is due at ``j``;
* ``v`` handles the batch (``shoal.vehicle.host.Host``) and answers ``Ack(j)`` with the
  counts of the Cmd / Tx it published, its next timer and its latest Status;
* what ``v`` published while handling batch ``j`` takes effect at world step ``j + r``
  (``r = reaction_steps``: ``vehicle.reaction_s`` in steps), in ``(vehicle id, order)``
  order; so before it steps from state ``k`` the world needs every batch ``<= k - r`` of
  every synchronised vehicle acknowledged, and nothing more: a vehicle that got nothing
  and has no timer due is not waited for.

A peer is ``sync`` (waited for), ``paused`` (held by a pause fault: its batches wait, it
is not waited for), ``dead`` (killed: ignored), ``restarting`` (the world waits for the
new process) or ``stalled`` (it did not answer within ``run.stall_grace_s`` of wall time:
no longer waited for; what it still sends is applied at the next step).  A vehicle that
answers slowly but says it is busy (``Busy``, from a thread of its process) is not stalled
(``world/loop.py`` ``check_stalls``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from shoal import wire
from shoal.vehicle.host import step_of

SYNC, PAUSED, DEAD, RESTARTING, STALLED = "sync", "paused", "dead", "restarting", "stalled"
#: the process faults the world schedules itself (the launcher only carries them out)
PROCESS_FAULTS = ("kill", "restart", "pause")


@dataclass
class Peer:
    """One vehicle as the world's barrier sees it."""

    vid: int
    state: str = SYNC
    senses: int = 0            # Senses published to it (this incarnation)
    rxs: int = 0               # Rx published to it
    acked: int = 0             # last step it acknowledged
    unacked: deque = field(default_factory=deque)  # steps whose Step it has not acked
    timer_step: int | None = None   # its next timer, as a world step (from its last ack)
    step_sent: int = 0         # last step a Step was sent for
    cmds: list = field(default_factory=list)   # Cmd payloads received, not yet assigned
    txs: list = field(default_factory=list)
    cmds_taken: int = 0        # how many of this incarnation's Cmd / Tx were assigned
    txs_taken: int = 0
    acks: deque = field(default_factory=deque)  # acks waiting for their Cmd / Tx
    status: wire.Status | None = None       # latest Status that took effect
    held: list = field(default_factory=list)  # (key, msg) held while paused
    waited: float = 0.0        # wall seconds it has kept the world waiting, in a row
    silent: float = 0.0        # of those, since it was last heard (an Ack or a Busy)

    def heard(self) -> None:
        """It answered (or is not waited for): both wait counters start again."""
        self.waited = self.silent = 0.0

    def overdue(self, waited: float, grace_s: float, busy_limit_s: float) -> str | None:
        """It kept the world waiting ``waited`` more wall seconds: why it is to be declared
        stalled, or None.  Silent (no Ack, no Busy) past ``grace_s``, or waited for past
        ``busy_limit_s`` although it says it is busy (docs/sync.md "Hangs")."""
        self.waited += waited
        self.silent += waited
        if self.silent > grace_s:
            return f"no answer for {self.silent:.1f} s"
        if self.waited > busy_limit_s:
            return f"busy, no answer for {self.waited:.1f} s"
        return None

    def taken(self, kind: str) -> None:
        """One Cmd / Tx of it took effect on arrival (it is not waited for)."""
        if kind == "cmd":
            self.cmds_taken += 1
        else:
            self.txs_taken += 1


class Barrier:
    """Every peer, the outputs waiting for their step, the completion view."""

    def __init__(self, ids, dt: float, reaction_steps: int):
        self.dt, self.r = dt, int(reaction_steps)
        self.peers = {int(v): Peer(int(v)) for v in ids}
        #: due step -> [(vid, order, kind, payload)] outputs waiting to take effect
        self.due: dict[int, list] = {}
        self.order = 0
        self.ignored = 0  # messages of dead incarnations

    # ------------------------------------------------------------------ world -> vehicle
    def sent(self, vid: int, kind: str) -> None:
        p = self.peers[vid]
        if kind == "sense":
            p.senses += 1
        else:
            p.rxs += 1

    def steps_to_send(self, step: int, touched) -> list[wire.Step]:
        """``Step`` marks after world step ``step``: to every synchronised peer it brought
        something (``touched``) or whose timer is due now."""
        out = []
        for vid in sorted(set(touched) | {v for v, p in self.peers.items()
                                          if p.timer_step is not None
                                          and p.timer_step <= step}):
            p = self.peers[vid]
            if p.state in (SYNC, STALLED) and p.step_sent < step:
                out.append(self._mark(p, step))
        return out

    def _mark(self, p: Peer, step: int) -> wire.Step:
        p.step_sent = step
        if p.state == SYNC:
            p.unacked.append(step)
        return wire.Step(dst=p.vid, step=step, t=step * self.dt, senses=p.senses, rxs=p.rxs)

    # ------------------------------------------------------------------ vehicle -> world
    def output(self, vid: int, kind: str, payload: bytes) -> None:
        """A Cmd / Tx of vehicle ``vid`` arrived (assigned to its step by a later ack)."""
        p = self.peers.get(vid)
        if p is None or p.state in (DEAD, RESTARTING):
            self.ignored += 1
            return
        (p.cmds if kind == "cmd" else p.txs).append(payload)
        self._settle_acks(p)

    def expects(self, vid: int, kind: str, seq: int) -> bool:
        """Is ``seq`` the next Cmd / Tx number of ``vid``'s incarnation (1, 2, ...)?  A dead
        one's are taken (and ignored) by :meth:`output`."""
        p = self.peers.get(vid)
        if p is None:
            return False
        if p.state in (DEAD, RESTARTING):
            return True
        taken, have = (p.cmds_taken, p.cmds) if kind == "cmd" else (p.txs_taken, p.txs)
        return seq == taken + len(have) + 1

    def ack(self, vid: int, ack: wire.Ack, world_step: int) -> list[wire.Step]:
        """An Ack arrived; returns a late ``Step`` if a timer it reports is already due."""
        p = self.peers.get(vid)
        if p is None or p.state in (DEAD, RESTARTING):
            self.ignored += 1
            return []
        p.acks.append(ack)
        self._settle_acks(p)
        if p.timer_step is not None and p.timer_step <= world_step and p.step_sent < world_step \
                and p.state in (SYNC, STALLED) and not p.acks:
            return [self._mark(p, world_step)]
        return []

    def _settle_acks(self, p: Peer) -> None:
        """Take every ack whose Cmd / Tx have all arrived, in order."""
        while p.acks:
            a = p.acks[0]
            nc, nt = a.cmds - p.cmds_taken, a.txs - p.txs_taken
            if p.state != STALLED and (nc > len(p.cmds) or nt > len(p.txs)):
                return
            p.acks.popleft()
            if p.state == STALLED:  # what it sent took effect on arrival
                p.status = a.status or p.status
                p.acked = max(p.acked, a.step)
                p.unacked.clear()
                p.timer_step = None if a.timer is None else step_of(a.timer, self.dt)
                continue
            cmds, p.cmds = p.cmds[:nc], p.cmds[nc:]
            txs, p.txs = p.txs[:nt], p.txs[nt:]
            p.cmds_taken, p.txs_taken = a.cmds, a.txs
            due = a.step + self.r
            lst = self.due.setdefault(due, [])
            for kind, items in (("cmd", cmds), ("tx", txs)):
                for data in items:
                    self.order += 1
                    lst.append((p.vid, self.order, kind, data))
            if a.status is not None:
                self.order += 1
                lst.append((p.vid, self.order, "status", a.status))
            p.acked = max(p.acked, a.step)
            while p.unacked and p.unacked[0] <= a.step:
                p.unacked.popleft()
            p.timer_step = None if a.timer is None else step_of(a.timer, self.dt)

    # ------------------------------------------------------------------ the step
    def waiting_for(self, k: int) -> list[int]:
        """Synchronised peers whose outputs for state ``k`` are not all in (empty: step)."""
        lim = k - self.r
        out = []
        for vid, p in self.peers.items():
            if p.state != SYNC:
                continue
            if (p.unacked and p.unacked[0] <= lim) or p.acks or \
                    (p.timer_step is not None and p.timer_step <= lim and p.step_sent < p.timer_step):
                out.append(vid)
        return out

    def take_due(self, k: int) -> list[tuple[int, str, object]]:
        """The outputs that take effect at state ``k``: (vid, kind, payload), in order."""
        items = []
        for step in [s for s in self.due if s <= k]:
            items.extend(self.due.pop(step))
        items.sort(key=lambda x: (x[0], x[1]))
        return [(vid, kind, data) for vid, _, kind, data in items]

    def all_acked(self) -> list[int]:
        """Synchronised peers that have not acknowledged every Step sent (the end barrier)."""
        return [v for v, p in self.peers.items() if p.state == SYNC and (p.unacked or p.acks)]

    # ------------------------------------------------------------------ faults
    def set_state(self, vid: int, state: str) -> None:
        p = self.peers[vid]
        if state == STALLED:  # what it sent before is not waited for either
            p.state = state
            self._settle_acks(p)
            for kind, items in (("cmd", p.cmds), ("tx", p.txs)):
                lst = self.due.setdefault(0, [])
                for data in items:
                    self.order += 1
                    lst.append((vid, self.order, kind, data))
                    p.taken(kind)
            p.cmds, p.txs = [], []
            return
        p.state = state
        if state in (DEAD, RESTARTING):  # what it sent that has not taken effect is lost
            for step in list(self.due):
                self.due[step] = [x for x in self.due[step] if x[0] != vid]
            p.cmds, p.txs, p.acks, p.unacked = [], [], deque(), deque()
            p.status, p.timer_step = None, None

    def reincarnate(self, vid: int) -> None:
        """A restarted vehicle's new process is up: counts start from zero."""
        old = self.peers[vid]
        self.peers[vid] = Peer(vid, step_sent=old.step_sent, acked=old.step_sent)

    def statuses(self) -> dict[int, wire.Status | None]:
        """Latest effective Status of every peer the formation counts (live ones)."""
        return {v: p.status for v, p in self.peers.items() if p.state not in (DEAD,)}
