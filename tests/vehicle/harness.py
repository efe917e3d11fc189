"""In-memory test bed: N real ``Vehicle`` state machines, a small kinematic fake world and the
REAL acoustic channel model, driven by a deterministic event loop with a virtual clock.

The fake world: point hulls (radius = half the hull diagonal) that execute TurnTo / Go / Stop
at the scenario's yaw rate and speed, circle obstacles that stop a hull (``blocked`` after
``BLOCK_S`` of pushing), an exact compass, odometry, and a geometric camera (range, field of
view, circles blocking the line of sight, obstacle points by ray casting, frame dropout).
Same seed, same run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from shoal import wire
from shoal.rng import stream
from shoal.scenario import Scenario
from shoal.vehicle.host import Host
from shoal.vehicle.machine import Vehicle
from shoal.world.channel import AcousticChannel

BLOCK_S = 0.5


@dataclass
class Body:
    x: float
    y: float
    h: float
    seq: int = 0
    kind: str = "idle"  # idle | turn | go
    state: str = "idle"
    target: float = 0.0
    dist: float = 0.0
    scale: float = 1.0
    travelled: float = 0.0
    pushing: float = 0.0
    moving: bool = False
    odom: np.ndarray = field(default_factory=lambda: np.zeros(2))
    frames: list = field(default_factory=list)  # (ready_t, seq)
    changed: bool = False


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class FakeWorld:
    def __init__(self, sc: Scenario, poses: dict[int, tuple[float, float, float]],
                 circles: Sequence[tuple[float, float, float]] = (), seed: int = 0,
                 move_frac: float = 0.0, img_sd: float = 0.0):
        self.sc = sc
        self.bodies = {v: Body(x, y, h) for v, (x, y, h) in poses.items()}
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.rng = stream(seed, "fakeworld")
        self.move_frac, self.img_sd = move_frac, img_sd
        self.radius = 0.5 * math.hypot(sc.vehicle.length_m, sc.vehicle.width_m)
        self.path: dict[int, list[tuple[float, float]]] = {v: [(x, y)] for v, (x, y, _) in
                                                            poses.items()}

    # -------------------------------------------------------------- commands
    def command(self, vid: int, cmd: wire.Cmd, now: float) -> None:
        b = self.bodies[vid]
        a = cmd.action
        if isinstance(a, wire.Frame):
            b.frames.append((now + self.sc.camera.latency_s + self.sc.camera.frame_interval_s,
                             cmd.seq))
            return
        b.seq, b.travelled, b.pushing, b.changed = cmd.seq, 0.0, 0.0, True
        if isinstance(a, wire.TurnTo):
            b.kind, b.state, b.target = "turn", "running", a.heading_deg % 360.0
        elif isinstance(a, wire.Go):
            b.kind, b.state, b.target, b.dist = "go", "running", a.heading_deg % 360.0, \
                a.distance_m
            b.scale = 1.0 + float(self.rng.uniform(-self.move_frac, self.move_frac))
        else:
            b.kind, b.state = "idle", "stopped"

    def _clear(self, x: float, y: float) -> bool:
        if not len(self.circles):
            return True
        d = np.hypot(self.circles[:, 0] - x, self.circles[:, 1] - y) - self.circles[:, 2]
        return bool(d.min() > self.radius)

    def step(self, dt: float) -> None:
        v = self.sc.vehicle
        for vid, b in self.bodies.items():
            if b.state != "running":
                continue
            err = _wrap(b.target - b.h)
            turn = max(-v.yaw_rate_deg_s * dt, min(v.yaw_rate_deg_s * dt, err))
            b.h = (b.h + turn) % 360.0
            if abs(_wrap(b.target - b.h)) > 1e-6:
                continue
            if b.kind == "turn":
                b.state, b.changed = "done", True
                continue
            ds = min(v.max_speed * dt, b.dist - b.travelled)
            true = ds * b.scale
            nx = b.x + true * math.cos(math.radians(b.h))
            ny = b.y + true * math.sin(math.radians(b.h))
            if self._clear(nx, ny):
                b.odom += (nx - b.x, ny - b.y)
                b.odom *= 1.0  # dead-reckoned = true / scale is applied when read
                b.x, b.y = nx, ny
                b.travelled += ds
                self.path[vid].append((nx, ny))
            else:
                b.pushing += dt
                if b.pushing >= BLOCK_S:
                    b.state, b.changed = "blocked", True
            if b.travelled >= b.dist - 1e-9:
                b.state, b.changed = "done", True

    # -------------------------------------------------------------- sensors
    def _los_clear(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Segments p -> q[k] (k, 2) clear of every circle."""
        if not len(self.circles):
            return np.ones(len(q), dtype=bool)
        c, r = self.circles[:, :2], self.circles[:, 2]
        d = q - p  # (k, 2)
        dd = np.maximum((d * d).sum(1), 1e-12)
        u = np.clip(((c[None] - p) * d[:, None]).sum(2) / dd[:, None], 0, 1)  # (k, m)
        near = p + u[..., None] * d[:, None]
        return (np.hypot(*(near - c[None]).transpose(2, 0, 1)) > r[None]).all(1)

    def _rays(self, p: np.ndarray, h: float) -> tuple[tuple[float, float], ...]:
        cam = self.sc.camera
        if not len(self.circles):
            return ()
        ang = np.radians(h + np.linspace(-cam.hfov_deg / 2, cam.hfov_deg / 2, cam.obstacle_rays))
        u = np.column_stack([np.cos(ang), np.sin(ang)])  # (n, 2)
        oc = self.circles[:, :2] - p  # (m, 2)
        b = u @ oc.T  # (n, m)
        disc = b**2 - (oc**2).sum(1)[None] + self.circles[:, 2][None] ** 2
        t = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
        t = np.where(t > 0, t, np.inf).min(1)
        hit = t <= cam.range_m
        return tuple((float(x), float(y)) for x, y in (u[hit] * t[hit, None]))

    def frame(self, vid: int, seq: int, now: float) -> wire.CameraFrame:
        cam, b = self.sc.camera, self.bodies[vid]
        if self.rng.random() < cam.dropout:
            return wire.CameraFrame(seq=seq, t_taken=now, heading_deg=b.h, ok=False)
        p = np.array([b.x, b.y])
        others = [o for o in self.bodies if o != vid]
        q = np.array([(self.bodies[o].x, self.bodies[o].y) for o in others]).reshape(-1, 2)
        rel = q - p
        dist = np.hypot(rel[:, 0], rel[:, 1])
        bearing = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
        off = np.abs((bearing - b.h + 180.0) % 360.0 - 180.0)
        ok = (dist <= cam.range_m) & (dist >= cam.min_range_m) & (off <= cam.hfov_deg / 2)
        ok &= self._los_clear(p, q)
        noise = self.rng.normal(0, self.img_sd, size=rel.shape) if self.img_sd else 0 * rel
        dets = tuple(wire.Detection(id=int(o), x=float(x), y=float(y))
                     for o, k, (x, y) in zip(others, ok, rel + noise, strict=True) if k)
        return wire.CameraFrame(seq=seq, t_taken=now, heading_deg=b.h, ok=True,
                                neighbours=dets, obstacles=self._rays(p, b.h))

    def sense(self, vid: int, now: float, frame: wire.CameraFrame | None) -> wire.Sense:
        b = self.bodies[vid]
        odom = b.odom / b.scale
        b.odom = np.zeros(2)
        b.changed = False
        return wire.Sense(dst=vid, t=now, compass_deg=b.h,
                          odom=(float(odom[0]), float(odom[1])),
                          autopilot=wire.Autopilot(seq=b.seq, state=b.state,
                                                   travelled_m=b.travelled),
                          frame=frame)


class Statue:
    """A vehicle body that does nothing (a neighbour already at its slot)."""

    phase = "arrived"
    plan = None

    def __init__(self, vid: int):
        self.vid = vid

    def handle(self, event, now):
        return []


class Harness:
    """N vehicles + fake world + real channel; :meth:`run` advances the virtual clock.

    Each vehicle runs in a :class:`shoal.vehicle.host.Host`, the one driver the agent
    process and the in-process runner use too: the harness only does the IO (the fake
    world's Senses and the channel's receptions in, commands and packets out)."""

    def __init__(self, sc: Scenario, poses: dict[int, tuple[float, float, float]], *,
                 circles=(), seed: int = 0, algo=None, dt: float = 0.1,
                 start_at: dict[int, float] | None = None, move_frac: float = 0.0,
                 img_sd: float = 0.0, vehicle_factory: Callable | None = None):
        self.sc, self.dt, self.t, self.k = sc, dt, 0.0, 0
        self.world = FakeWorld(sc, poses, circles, seed, move_frac, img_sd)
        self.ids = sorted(poses)
        self.channel = AcousticChannel(sc.channel, stream(seed, "channel"), self.ids, seed=seed)
        make = vehicle_factory or (lambda v: Vehicle(v, sc, stream(seed, "vehicle", v), algo))
        self._make = lambda v: Host(v, sc, None, vehicle=make(v), dt=dt)
        self.hosts = {v: self._make(v) for v in self.ids}
        self.status: dict[int, list[wire.Status]] = {v: [] for v in self.ids}
        self.start_at = {v: 0.0 for v in self.ids} | dict(start_at or {})
        self.started: set[int] = set()
        self.dead: set[int] = set()
        self._next_sense = {v: 0.0 for v in self.ids}
        #: every plan any vehicle made: (vid, EpochPlan), in the order they were made
        self.plans: list[tuple[int, object]] = []

    @property
    def vehicles(self) -> dict:
        return {v: h.vehicle for v, h in self.hosts.items()}

    # -------------------------------------------------------------- plumbing
    def positions(self) -> dict[int, tuple[float, float]]:
        return {v: (b.x, b.y) for v, b in self.world.bodies.items() if v not in self.dead}

    def _deliver(self, vid: int, senses=(), rxs=()) -> None:
        if vid in self.dead or vid not in self.started:
            return
        host = self.hosts[vid]
        before = getattr(host.vehicle, "plan", None)
        out = host.deliver(self.k, self.t, senses, rxs)
        plan = getattr(host.vehicle, "plan", None)
        if plan is not None and plan is not before:
            self.plans.append((vid, plan))
        self._apply(vid, out)

    def adopt(self, vid: int, plan, loop: str | None = None) -> None:
        """Hand ``plan`` to vehicle ``vid`` directly (no scan, no sharing)."""
        self.started.add(vid)
        self._apply(vid, self.hosts[vid].adopt(plan, self.t, loop))

    def _apply(self, vid: int, msgs) -> None:
        for m in msgs:
            if isinstance(m, wire.Cmd):
                assert m.src == vid
                self.world.command(vid, m, self.t)
            elif isinstance(m, wire.Tx):
                assert len(m.payload) <= self.sc.channel.max_packet_bytes
                self.channel.submit(self.t, vid, m.dst, m.payload, self.positions())
            elif isinstance(m, wire.Status):
                self.status[vid].append(m)

    def kill(self, vid: int) -> None:
        self.dead.add(vid)

    def restart(self, vid: int) -> None:
        """The vehicle's process restarts: a fresh state machine, same body, same seed."""
        self.hosts[vid] = self._make(vid)
        self._deliver(vid, [self.world.sense(vid, self.t, None)])

    def plans_by_epoch(self) -> dict:
        out: dict = {}
        for vid, p in self.plans:
            out.setdefault(p.epoch, []).append((vid, p))
        return out

    def inject(self, vid: int, src: int, payload: bytes) -> None:
        """Deliver an arbitrary payload to ``vid`` as if ``src`` had sent it."""
        self._deliver(vid, rxs=[wire.Rx(dst=vid, src=src, pid=0, t_sent=self.t, t=self.t,
                                        payload=payload)])

    def step(self) -> None:
        self.k += 1
        self.t = round(self.t + self.dt, 9)
        w = self.world
        for v in self.ids:
            if v not in self.started and v not in self.dead and self.t >= self.start_at[v]:
                self.started.add(v)
                self._deliver(v, [w.sense(v, self.t, None)])
        w.step(self.dt)
        rxs: dict[int, list] = {v: [] for v in self.ids}
        for d in self.channel.poll(self.t, self.positions()):
            rxs[d.dst].append(wire.Rx(dst=d.dst, src=d.src, pid=d.pid, t_sent=d.t_sent,
                                      t=self.t, payload=d.payload))
        for v in self.ids:
            b = w.bodies[v]
            ready = [s for at, s in b.frames if at <= self.t + 1e-9]
            b.frames = [(at, s) for at, s in b.frames if at > self.t + 1e-9]
            frames = [w.frame(v, s, self.t) for s in ready]
            senses = []
            if b.changed or frames or self.t >= self._next_sense[v]:
                self._next_sense[v] = self.t + 1.0 / self.sc.world.sense_hz
                senses.append(w.sense(v, self.t, frames[0] if frames else None))
                senses += [w.sense(v, self.t, f) for f in frames[1:]]
            self._deliver(v, senses, rxs[v])

    def run(self, until: float, stop: Callable[[Harness], bool] | None = None,
            every: float = 1.0) -> float:
        """Advance until sim time ``until`` or until ``stop(self)`` (checked each ``every`` s)."""
        check = self.t + every
        while self.t < until:
            self.step()
            if stop is not None and self.t >= check:
                check = self.t + every
                if stop(self):
                    break
        return self.t

    # -------------------------------------------------------------- views
    def live(self) -> list[int]:
        return [v for v in self.ids if v not in self.dead]

    def phases(self) -> dict[int, str]:
        return {v: self.vehicles[v].phase for v in self.live()}

    def all_in(self, phases: Sequence[str]) -> bool:
        return all(self.vehicles[v].phase in phases for v in self.live())
