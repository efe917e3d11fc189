"""The view's data side: bus messages in (:meth:`Hub.tap`), compact page updates out.

:meth:`Hub.tap` is a :attr:`RunState.observers` entry: it runs in the recorder's thread for
every message recorded and only appends to bounded deques (a Sense or Cmd, the bulk of a
run, returns at once), so it never blocks or slows the recorder.  :meth:`Hub.flush`, called
by the server thread about ten times a wall second (or by the replay every half sim
second), empties those deques into one *update* — a JSON-ready dict of lists — feeds the
hub's own :class:`RunState` (so the plan and the formation errors are computed exactly as
``summary.json`` computes them) and appends the update to :attr:`history`, which a page
that connects later receives first (a live hub keeps only the last rings and a frame per
sim second there, so an hour-long run does not grow the launcher).  When the recorder outruns the server thread, the
deques drop their oldest Tx / Rx (counted in ``decimated``), never a Status or an Event.

Update lists (times in sim seconds):

* ``frames``: ``[t, [id, x, y, heading_deg, ...]]`` — every Truth sample;
* ``status``: ``[t, id, phase, epoch]``;
* ``tx``: ``[t, src, dst]``; ``rx``: ``[t_sent, src, dst, t]`` (an acoustic delivery);
* ``events``: ``[t, kind, detail]``;
* ``plans``: ``{"t", "epoch", "slots": [[id, ord, x, y]], "links": [[child, parent]]}``
  (world frame; only when the plan changed);
* ``metrics``: ``[t, max_rel_distance_error, max_rel_angle_error, {phase: count}]``.
"""

from __future__ import annotations

from collections import deque

from shoal import scenario as sc
from shoal import wire
from shoal.launch.analysis.state import RunState

#: RGB per phase: the colours of replay.mp4 (launch/analysis/video.py), shared with the page
PHASE_RGB = {"scan": (0, 120, 200), "share": (200, 0, 200), "plan": (255, 160, 0),
             "transit": (220, 40, 40), "adwcc": (0, 170, 0), "consensus": (0, 150, 90),
             "arrived": (30, 30, 30), "rejoin": (140, 90, 30), "lost": (150, 150, 150)}
UNKNOWN_RGB = (120, 120, 120)
ROCK_RGB = (70, 110, 160)
#: bounds of the deques between the recorder thread and the server thread
MAX_QUEUED_TX, MAX_QUEUED_RX, MAX_QUEUED_TRUTH = 4000, 20000, 4000
#: at most this many rings / deliveries go to the page per live update (evenly thinned)
LIVE_TX_PER_UPDATE, LIVE_RX_PER_UPDATE = 300, 1500
METRIC_DT = 0.5  # sim seconds between two formation-error samples
#: what a live hub keeps for a page that connects late: the last rings and deliveries, and
#: truth frames at least this many sim seconds apart (every frame goes to connected pages)
HISTORY_TX, HISTORY_RX, HISTORY_FRAME_DT = 2000, 20000, 1.0
_LISTS = ("frames", "status", "tx", "rx", "events", "plans", "metrics")


def thin(items: list, cap: int | None) -> list:
    """At most ``cap`` of ``items``, evenly spaced (all of them when ``cap`` is None)."""
    if cap is None or len(items) <= cap:
        return items
    step = len(items) / cap
    return [items[int(k * step)] for k in range(cap)]


def scenario_info(s: sc.Scenario) -> dict:
    """What the page needs of the scenario: rocks, arena, camera, channel, hull size."""
    rocks = []
    for ob in s.obstacles:
        if ob.circle is not None:
            rocks.append({"circle": [ob.circle.center[0], ob.circle.center[1],
                                     ob.circle.radius]})
        else:
            rocks.append({"polygon": [list(p) for p in ob.polygon]})
    return {"name": s.name, "seed": s.seed, "count": s.swarm.count, "rocks": rocks,
            "arena": [list(p) for p in s.world.arena],
            "camera": {"hfov_deg": s.camera.hfov_deg, "range_m": s.camera.range_m},
            "channel": {"sound_speed_mps": s.channel.sound_speed_mps,
                        "range_m": s.channel.range_m},
            "hull": {"length_m": s.vehicle.length_m, "width_m": s.vehicle.width_m},
            "truth_hz": s.world.truth_hz, "rtf": min(sc.rtf_cap(s), 1000.0),
            "max_sim_s": s.run.max_sim_s}


def init_message(s: sc.Scenario, mode: str) -> dict:
    return {"type": "init", "mode": mode, "scenario": scenario_info(s),
            "colours": {"phases": PHASE_RGB, "unknown": UNKNOWN_RGB, "rock": ROCK_RGB}}


class Hub:
    """Collects one run's messages for the page (see the module docstring)."""

    def __init__(self, s: sc.Scenario, run: str = "view", live: bool = True):
        self.s, self.live = s, live
        self._truth: deque = deque(maxlen=MAX_QUEUED_TRUTH)
        self._tx: deque = deque(maxlen=MAX_QUEUED_TX)
        self._rx: deque = deque(maxlen=MAX_QUEUED_RX)
        self._status: deque = deque()
        self._events: deque = deque()
        self.seen = {"Truth": 0, "Tx": 0, "Rx": 0}  # counted by tap (recorder thread)
        self.taken = {"Truth": 0, "Tx": 0, "Rx": 0}  # counted by flush (server thread)
        self.state = RunState(run, s.swarm.count)
        self.history: dict = {k: [] for k in _LISTS}
        if live:  # a long live run must not grow the launcher: past rings are not kept
            self.history["tx"] = deque(maxlen=HISTORY_TX)
            self.history["rx"] = deque(maxlen=HISTORY_RX)
        self._history_frame_t = -1e18
        self._last_frame: list | None = None
        self.thinned = {"tx": 0, "rx": 0}
        self._plan_key = None
        self._metric_t = -1e18
        self.t = 0.0

    # ------------------------------------------------------------------ recorder thread
    def tap(self, key: str, msg) -> None:
        """One recorded message (a :attr:`RunState.observers` entry): O(1), no locks."""
        cls = type(msg)
        if cls is wire.Sense or cls is wire.Cmd:
            return
        if cls is wire.Rx:
            self.seen["Rx"] += 1
            self._rx.append((msg.t_sent, msg.src, msg.dst, msg.t))
        elif cls is wire.Tx:
            self.seen["Tx"] += 1
            self._tx.append((msg.t, msg.src, msg.dst))
        elif cls is wire.Truth:
            self.seen["Truth"] += 1
            self._truth.append(msg)
        elif cls is wire.Status or cls is wire.Event:
            (self._status if cls is wire.Status else self._events).append((key, msg))
        elif cls is wire.Clock:
            self.t = max(self.t, msg.t)

    # ------------------------------------------------------------------ server thread
    @staticmethod
    def _drain(q: deque) -> list:
        out = []
        try:
            while True:
                out.append(q.popleft())
        except IndexError:
            return out

    def flush(self) -> dict:
        """Everything tapped since the last flush as one update (also kept in history)."""
        truths, statuses = self._drain(self._truth), self._drain(self._status)
        events, txs, rxs = self._drain(self._events), self._drain(self._tx), self._drain(self._rx)
        up: dict = {k: [] for k in _LISTS}
        for n, got in (("Truth", truths), ("Tx", txs), ("Rx", rxs)):
            self.taken[n] += len(got)
        st = self.state
        for key, m in sorted(statuses + events + [(None, m) for m in truths],
                             key=lambda km: km[1].t):
            st.feed(key or "", m)
            self.t = max(self.t, m.t)
            if type(m) is wire.Truth:
                up["frames"].append([m.t, [v for p in m.poses
                                           for v in (p.id, p.x, p.y, p.heading_deg)]])
            elif type(m) is wire.Status:
                up["status"].append([m.t, m.src, m.phase, m.epoch])
            else:
                up["events"].append([m.t, m.kind, dict(m.detail)])
        up["tx"] = [list(x) for x in thin(txs, LIVE_TX_PER_UPDATE if self.live else None)]
        up["rx"] = [list(x) for x in thin(rxs, LIVE_RX_PER_UPDATE if self.live else None)]
        self.thinned["tx"] += len(txs) - len(up["tx"])
        self.thinned["rx"] += len(rxs) - len(up["rx"])
        if statuses:
            plan = self._plan()
            if plan is not None:
                up["plans"].append(plan)
        if truths and self.t - self._metric_t >= METRIC_DT:
            self._metric_t = self.t
            up["metrics"].append(self._metric())
        up["t"] = self.t
        for k in _LISTS:
            if k != "frames":
                self.history[k].extend(up[k])
        for f in up["frames"]:  # live: a late page gets one frame per HISTORY_FRAME_DT
            if not self.live or f[0] - self._history_frame_t >= HISTORY_FRAME_DT:
                self.history["frames"].append(f)
                self._history_frame_t = f[0]
        if up["frames"]:
            self._last_frame = up["frames"][-1]
        up["decimated"] = self.decimated()
        return up

    def decimated(self) -> dict:
        """Messages the page did not get: dropped by a full deque or thinned, by kind."""
        lost = {n: max(0, self.seen[n] - self.taken[n] - len(q))
                for n, q in (("Truth", self._truth), ("Tx", self._tx), ("Rx", self._rx))}
        return {"truth": lost["Truth"], "tx": lost["Tx"] + self.thinned["tx"],
                "rx": lost["Rx"] + self.thinned["rx"]}

    def _plan(self) -> dict | None:
        """The agreed pattern in the world frame, when it differs from the last one sent."""
        from shoal.launch.analysis.summary import parent_ords, plan_in_world

        st = self.state
        if not st.initial:
            return None
        try:
            ord_of, slot_world, _axis, members = plan_in_world(st, st.initial,
                                                                  st.final_epoch())
        except Exception:  # a half-formed plan mid-run must never stop the view
            return None
        if not ord_of:
            return None
        slots = [[v, ord_of[v], float(slot_world[v][0]), float(slot_world[v][1])]
                 for v in sorted(ord_of)]
        key = tuple(map(tuple, slots))
        if key == self._plan_key:
            return None
        self._plan_key = key
        vid_of = {o: v for v, o in ord_of.items()}
        parents = parent_ords(self.s, len(members) or len(ord_of))
        links = [[v, vid_of[parents[o]]] for v, o in sorted(ord_of.items())
                 if o < len(parents) and parents[o] is not None and parents[o] in vid_of]
        return {"t": self.t, "epoch": st.final_epoch(), "slots": slots, "links": links}

    def _metric(self) -> list:
        from shoal.launch.analysis.summary import live_errors

        try:
            err = live_errors(self.s, self.state)
        except Exception:  # as the progress line: a half-formed plan is no error
            err = None
        d, a = err if err is not None else (None, None)
        return [self.t, d, a, dict(self.state.phase_counts())]

    def snapshot(self) -> dict:
        """Everything so far as one update (what a page that connects now receives first)."""
        snap = {k: list(self.history[k]) for k in _LISTS}
        last = self._last_frame
        if last is not None and (not snap["frames"] or snap["frames"][-1][0] < last[0]):
            snap["frames"].append(last)  # the newest poses, whatever the history keeps
        snap.update(t=self.t, decimated=self.decimated())
        return snap
