"""The sans-IO world: physics, autopilots, sensors and the acoustic channel in one loop.

No zenoh, no wall clock: ``world/process.py`` feeds it the raw bytes that arrive on
``agent/<id>/{cmd,tx}`` (:meth:`World.handle`), calls :meth:`World.step` once per ``dt``
paced to the real-time factor, and publishes what it returns.  Same scenario + same
sequence of ``handle`` calls between steps -> identical outputs, bit for bit: every random
draw comes from a ``shoal.rng`` stream ("channel"; ("camera", id); ("compass", id);
("odom", id); ("move", id); the spawn's "spawn").

One step at sim time t -> t + dt:

1. scheduled world faults due by t are applied (channel / camera / compass kinds of the
   scenario's ``[[faults]]``; process kinds are the launcher's), timed faults expire;
2. camera frames allowed by t are taken (pose at t) and queued for ``latency_s``;
3. the autopilots command thrust and yaw, pymunk advances dt, dead reckoning / done / blocked;
4. outputs, in this order: ``world/event`` (faults applied), ``world/clock`` and
   ``world/truth`` (every ``1 / truth_hz``), then per vehicle in id order its ``Sense``
   (every ``1 / sense_hz`` and at once when its autopilot changed state or a frame is ready;
   one frame per Sense), then the channel's deliveries as ``Rx`` in arrival order.
"""

import math
from collections.abc import Iterator, Mapping

import msgspec
import numpy as np

from shoal import keys, spawn, wire
from shoal import scenario as sc
from shoal.ids import VehicleId, vehicle_ids
from shoal.rng import stream
from shoal.scenario import Fault, Scenario

from .autopilot import Autopilots
from .camera import Cameras
from .channel import AcousticChannel
from .physics import Physics
from .sensors import Compass, Odometry

#: fault kinds the world applies; kill, restart, pause, world-restart are the launcher's and
#: are ignored here (counted as ``drops["fault"]["not_world"]``)
WORLD_FAULTS = ("partition", "loss", "delay", "duplicate", "reorder", "blackout", "misread",
                "compass-bias", "swizzle")
#: channel faults the world does not implement: rejected (drops["fault"]["invalid"],
#: Event "fault-rejected")
UNSUPPORTED_FAULTS: tuple[str, ...] = ()
_EPS = 1e-9


class _LivePositions(Mapping):
    """vid -> (x, y) read from the physics' position array at the time of the lookup."""

    def __init__(self, pos: np.ndarray, index: dict[int, int]):
        self._pos, self._index = pos, index
        self._rows: dict[tuple, np.ndarray] = {}  # receivers tuple -> row indices

    def __getitem__(self, vid) -> tuple[float, float]:
        k = self._index[int(vid)]
        return float(self._pos[k, 0]), float(self._pos[k, 1])

    def get(self, vid, default=None):
        k = self._index.get(int(vid))
        return default if k is None else (float(self._pos[k, 0]), float(self._pos[k, 1]))

    def __iter__(self) -> Iterator[VehicleId]:
        return (VehicleId(v) for v in self._index)

    def take(self, ids: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Positions of ``ids`` as an (n, 2) array (NaN for an unknown id) and the mask of
        the unknown ones: one gather (the channel's fan-out to every receiver)."""
        rows = self._rows.get(ids)
        if rows is None:
            rows = np.array([self._index.get(int(v), -1) for v in ids], dtype=np.intp)
            if len(self._rows) > 4 * len(self._index) + 16:
                self._rows.clear()
            self._rows[ids] = rows
        absent = rows < 0
        xy = self._pos[np.where(absent, 0, rows)]
        xy[absent] = np.nan
        return xy.reshape(len(ids), 2), absent

    def __len__(self) -> int:
        return len(self._index)


class World:
    """One simulated sea with N vehicles (ids 1..N); see the module docstring."""

    def __init__(self, scenario: Scenario, run: str, schedule_faults: bool = True):
        s = self.s = scenario
        self.run = run
        keys.prefix(run)  # validates the run name
        self.ids = vehicle_ids(s.swarm.count)
        self._index = {int(v): k for k, v in enumerate(self.ids)}
        self.initial = spawn.initial_poses(s)
        seed = s.seed
        self.physics = Physics(s, self.initial)
        self.autopilot = Autopilots(s, self.ids, [stream(seed, "move", v) for v in self.ids],
                                    self.physics.angle, self.physics.pos)
        self.compass = Compass(s, [stream(seed, "compass", v) for v in self.ids])
        self.odom = Odometry(s, [stream(seed, "odom", v) for v in self.ids])
        cameras = Cameras
        if s.camera.mode == "rendered":   # OpenCV rendering + ArUco (world/camera_rendered.py)
            from .camera_rendered import RenderedCameras as cameras
        self.cameras = cameras(s, self.physics, [stream(seed, "camera", v) for v in self.ids])
        self.channel = AcousticChannel(s.channel, stream(seed, "channel"), self.ids, seed=seed)
        self.t = 0.0
        self.steps = 0
        self.drops: dict[str, dict[str, int]] = {"cmd": {}, "tx": {}, "fault": {}}
        self.accepted = {"cmd": 0, "tx": 0}
        self.faults_applied: list[dict] = []
        self.distance = np.zeros(len(self.ids))
        self._lag_max = 0.0
        self._lag_sum = 0.0
        self._scheduled = sorted(
            (f for f in s.faults
             if f.kind in WORLD_FAULTS + UNSUPPORTED_FAULTS and schedule_faults),
            key=lambda f: f.at_s)
        self._misread_until: dict[int, float] = {}
        self._swizzle_steps: list[tuple[float, tuple[int, ...]]] = []
        self._swizzles = 0
        self._events: list[wire.Event] = []
        self._contacts: list[tuple[int, int, float]] = []
        self._sense_every = max(1, round(1.0 / (s.world.sense_hz * s.world.dt)))
        self._truth_every = max(1, math.floor(1.0 / (s.world.truth_hz * s.world.dt) + _EPS))
        self._positions = _LivePositions(self.physics.pos, self._index)
        self._sense_keys = [keys.agent(run, v, "sense") for v in self.ids]
        self._rx_keys = {int(v): keys.agent(run, v, "rx") for v in self.ids}
        self._clock_key, self._truth_key = keys.world(run, "clock"), keys.world(run, "truth")
        self._event_key = keys.world(run, "event")

    # ------------------------------------------------------------------ inbound
    def _drop(self, kind: str, reason: str) -> None:
        d = self.drops.setdefault(kind, {})
        d[reason] = d.get(reason, 0) + 1

    def positions(self) -> Mapping[VehicleId, tuple[float, float]]:
        """True positions now (for the channel): a live read-only view, no copy per step."""
        return self._positions

    def handle(self, vid: VehicleId, kind: str, data: bytes) -> None:
        """Raw bytes from ``agent/<vid>/<kind>``; bad ones are dropped and counted."""
        if kind not in ("cmd", "tx"):
            self._drop(str(kind)[:32], "unexpected")
            return
        try:
            vid = VehicleId(int(vid))
            msg = wire.decode_from(bytes(data), wire.Cmd if kind == "cmd" else wire.Tx, vid)
            k = self._index.get(int(vid))
            if k is None:
                raise wire.WireError("invalid", f"no vehicle {vid}")
        except (wire.WireError, TypeError, ValueError) as e:
            reason = e.reason if isinstance(e, wire.WireError) else "malformed"
            self._drop(kind, reason)
            if kind == "tx":
                self.channel.reject(self.t, vid if isinstance(vid, int) else 0, reason)
            return
        self.accepted[kind] += 1
        if kind == "tx":
            self.channel.submit(self.t, vid, VehicleId(msg.dst), msg.payload, self.positions())
            return
        lag = max(0.0, self.t - msg.t)
        self._lag_max, self._lag_sum = max(self._lag_max, lag), self._lag_sum + lag
        if isinstance(msg.action, wire.Frame):
            if not self.cameras.request(k, msg.seq):
                self.accepted[kind] -= 1
                self._drop(kind, "frame_queue_full")
        else:
            self.autopilot.command(k, msg.seq, msg.action, self.t, self.physics.pos[k])

    def link_lost(self, vid: int) -> None:
        """Vehicle ``vid``'s process vanished (its liveliness token is gone): its autopilot's
        lost-link failsafe holds the hull where it is (:meth:`Autopilots.failsafe`)."""
        k = self._index.get(int(vid))
        if k is not None:
            self.autopilot.failsafe(k, self.physics.pos)
            self._events.append(wire.Event(t=self.t, kind="failsafe",
                                           detail={"vehicle": int(vid), "reason": "link-lost"}))

    # ------------------------------------------------------------------ faults
    def apply_fault(self, fault: dict) -> None:
        """Apply a channel / camera / compass fault now (a Ctl fault or a scheduled one).

        ``fault`` has the fields of ``scenario.Fault`` (``at_s`` optional).  A bad one is
        counted in ``drops["fault"]`` and reported as an ``Event("fault-rejected")``; never
        raises.
        """
        try:
            f = msgspec.convert({"at_s": self.t, **dict(fault)}, Fault)
            self._apply(f)
        except (msgspec.ValidationError, TypeError, ValueError, KeyError) as e:
            self._drop("fault", "invalid")
            self._events.append(wire.Event(t=self.t, kind="fault-rejected",
                                           detail={"error": str(e)[:400]}))

    def _apply(self, f: Fault) -> None:
        if f.kind in UNSUPPORTED_FAULTS:
            raise ValueError(f"fault '{f.kind}' is not implemented by the world yet")
        if f.kind not in WORLD_FAULTS:
            self._drop("fault", "not_world")
            return
        until = self.t + f.duration_s if f.duration_s is not None else math.inf
        k = None
        if f.vehicle is not None:
            k = self._index.get(f.vehicle)
            if k is None:
                raise ValueError(f"fault names vehicle {f.vehicle} of {len(self.ids)}")
        if f.kind == "partition":
            self.channel.set_partition(f.groups, f.one_way, until)
        elif f.kind in ("loss", "duplicate", "reorder"):
            self.channel.set_burst(f.kind, 1.0 if f.value is None else f.value, until)
        elif f.kind == "delay":
            value = self.s.channel.reorder_delay_s if f.value is None else f.value
            self.channel.set_burst("delay", value, until)
        elif f.kind == "blackout":
            self.cameras.blackout_until[k] = until
        elif f.kind == "misread":
            self.cameras.misread_p[k] = 0.5 if f.value is None else f.value
            self._misread_until[k] = until
        elif f.kind == "compass-bias":
            if f.value is None:
                raise ValueError("fault 'compass-bias' needs 'value' (degrees added to the bias)")
            self.compass.jump(k, f.value)
        elif f.kind == "swizzle":
            self._swizzle(f)
        detail = {key: val for key, val in msgspec.to_builtins(f).items() if val is not None}
        detail.pop("at_s", None)
        self.faults_applied.append({"t": self.t, **detail})
        self._events.append(wire.Event(t=self.t, kind="fault", detail=detail))

    def _swizzle(self, f: Fault) -> None:
        """FoundationDB's "swizzle-clogging" with node cuts: clog ``value`` vehicles (default
        half, rounded up) one at a time, every ``h`` s, then unclog them in another random
        order; a clogged vehicle has every link cut (a singleton partition group), so the
        cut set grows and shrinks one vehicle at a time.  ``h = duration / (2k - 1)``: the
        last one heals at ``at + duration``.  Order from stream (seed, "swizzle", index).
        Per-link cuts (one pair at a time) would need a link-level channel API; node cuts
        are expressible with ``set_partition`` (docs/reliability.md)."""
        n = len(self.ids)
        k = math.ceil(n / 2) if f.value is None else int(f.value)
        if not 1 <= k <= n or f.value is not None and k != f.value:
            raise ValueError(f"fault 'swizzle' value {f.value} is not a count in 1..{n}")
        rng = stream(self.s.seed, "swizzle", self._swizzles)
        self._swizzles += 1
        chosen = [int(self.ids[i]) for i in rng.permutation(n)[:k]]
        heal = [chosen[i] for i in rng.permutation(k)]
        h = f.duration_s / (2 * k - 1) if k > 1 else f.duration_s
        steps = [(self.t + i * h, tuple(sorted(chosen[:i + 1]))) for i in range(k)]
        steps += [(self.t + (k + j) * h, tuple(sorted(set(chosen) - set(heal[:j + 1]))))
                  for j in range(k)]
        self._swizzle_steps = sorted(self._swizzle_steps + steps)

    def _swizzle_due(self) -> None:
        while self._swizzle_steps and self._swizzle_steps[0][0] <= self.t + _EPS:
            _, clogged = self._swizzle_steps.pop(0)
            if clogged:
                self.channel.set_partition([[v] for v in clogged], False, math.inf)
            else:
                self.channel.clear_partition()
            self._events.append(wire.Event(t=self.t, kind="fault", detail={
                "kind": "swizzle-step", "clogged": list(clogged)}))

    def _faults_due(self) -> None:
        while self._scheduled and self._scheduled[0].at_s <= self.t + _EPS:
            f = self._scheduled.pop(0)
            try:
                self._apply(f)
            except ValueError as e:
                self._drop("fault", "invalid")
                self._events.append(wire.Event(t=self.t, kind="fault-rejected",
                                               detail={"error": str(e)[:400]}))
        self._swizzle_due()
        for k, until in list(self._misread_until.items()):
            if self.t + _EPS >= until:
                self.cameras.misread_p[k] = self.s.camera.misread_p
                del self._misread_until[k]

    # ------------------------------------------------------------------ stepping
    def step(self) -> list[tuple[str, wire.Message]]:
        """Advance one dt; the outbound messages with their full keys, deterministic order."""
        ph, ap = self.physics, self.autopilot
        self._faults_due()
        self.cameras.take_due(self.t, lambda k: self.compass.read(k, ph.angle[k]))
        goal = ap.true_target(self.compass.offset_rad())
        v, w = ap.control(ph.pos, ph.angle, goal)
        before = ph.pos.copy()
        ph.step(v, w)
        self.steps += 1
        self.t = self.steps * self.s.world.dt
        disp = ph.pos - before
        self.distance += np.hypot(disp[:, 0], disp[:, 1])
        self.odom.accumulate(disp, ap.scale, ap.hidden_turn())
        along = disp[:, 0] * np.cos(goal) + disp[:, 1] * np.sin(goal)
        ap.update(self.t, along, ph.pos, ph.angle, ph.vel, ph.pushing(goal), goal)
        self._contacts.extend(ph.new_contacts)
        return self._outputs()

    def _outputs(self) -> list[tuple[str, wire.Message]]:
        out: list[tuple[str, wire.Message]] = [(self._event_key, e) for e in self._events]
        self._events = []
        if (self.steps - 1) % self._truth_every == 0:
            out.append((self._clock_key, wire.Clock(t=self.t, step=self.steps,
                                                    rtf=min(sc.rtf_cap(self.s), 1e6))))
            out.append((self._truth_key, wire.Truth(
                t=self.t, poses=self.physics.poses(),
                contacts=tuple((a, b, min(sp, 1e6)) for a, b, sp in self._contacts))))
            self._contacts = []
        frames: dict[int, list[wire.CameraFrame]] = {}
        for k, frame in self.cameras.ready(self.t):
            frames.setdefault(k, []).append(frame)
        due = set(self.autopilot.take_changed()) | set(frames)
        if (self.steps - 1) % self._sense_every == 0:
            due = range(len(self.ids))
        for k in sorted(due):
            for frame in frames.get(k) or [None]:
                out.append((self._sense_keys[k], self._sense(k, frame)))
        a = self.channel.poll_columns(self.t, self.positions())
        if len(a):
            rkeys, pl, rx = self._rx_keys, a.payloads, wire.Rx
            out.extend((rkeys[d], rx(d, s, p, ts, t, pl[b]))  # Rx's field order
                       for p, s, d, ts, t, b in zip(
                           a.pid.tolist(), a.src.tolist(), a.dst.tolist(), a.t_sent.tolist(),
                           a.t.tolist(), a.block.tolist(), strict=True))
        return out

    def _sense(self, k: int, frame: wire.CameraFrame | None) -> wire.Sense:
        return wire.Sense(
            dst=int(self.ids[k]), t=self.t,
            compass_deg=self.compass.read(k, self.physics.angle[k]),
            odom=self.odom.read(k, self.compass.bias[k]),
            autopilot=self.autopilot.status(k), frame=frame)

    # ------------------------------------------------------------------ the record
    def finish(self) -> None:
        """End of run: packets still in the water are dropped as ``in_flight``."""
        self.channel.finish(self.t)

    def report(self, finish: bool = True) -> dict:
        """JSON-able summary of the run so far (``finish`` flushes the channel first)."""
        if finish:
            self.finish()
        cmds = max(1, self.accepted["cmd"])
        contacts = [{"a": a, "b": b, "max_speed": sp}
                    for (a, b), sp in sorted(self.physics.contact_max.items())]
        hull = [c["max_speed"] for c in contacts if c["b"] != 0]
        return {
            "t": self.t,
            "steps": self.steps,
            "initial": [[p.id, p.x, p.y, p.heading_deg] for p in self.initial],
            "final": [[p.id, p.x, p.y, p.heading_deg] for p in self.physics.poses()],
            "distance_m": {str(v): float(d) for v, d in zip(self.ids, self.distance,
                                                            strict=True)},
            "traffic": self.channel.accounting(),
            "accepted": dict(self.accepted),
            "drops": {k: dict(sorted(v.items())) for k, v in sorted(self.drops.items())},
            "contacts": contacts,
            "max_hull_contact_speed": max(hull, default=0.0),
            "faults": list(self.faults_applied),
            "camera": {"frames": self.cameras.frames_taken, "ok": self.cameras.frames_ok,
                       "detections": self.cameras.detections,
                       "misreads": self.cameras.misreads,
                       **getattr(self.cameras, "stats", dict)()},
            "cmd_lag_s": {"max": self._lag_max, "mean": self._lag_sum / cmds},
        }
