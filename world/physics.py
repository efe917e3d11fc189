"""The hulls and the sea floor's rocks in pymunk (planar rigid bodies).

* Each vehicle is a dynamic box body (``[vehicle] length_m x width_m``, ``mass_kg``) with
  an infinite moment of inertia: its yaw is driven kinematically (the autopilot sets the
  angular velocity within ``yaw_rate_deg_s``), collisions push it but never spin it.
* Forces per step: thrust toward the autopilot's commanded ground velocity, and linear +
  quadratic drag on the velocity relative to the water, in the body frame, with a larger
  sway than surge coefficient (:data:`SWAY_DRAG_RATIO`, an assumption: a box is bluffer
  side-on).  Maximum thrust equals the surge drag at ``max_speed``, so full thrust holds
  exactly ``max_speed`` in still water.  The thrust is a vector in the body plane (the
  CISCREA has vectored horizontal thrusters), so a hull can hold its track across a
  current within its thrust.
* Obstacles: static circles and polygons; a concave polygon is split into convex pieces with
  ``pymunk.autogeometry.convex_decomposition``.  The arena is four static segments.
* Contacts are read after each step from ``pymunk.batch``; for each hull pair / hull-rock
  pair the relative speed at first contact is recorded (the safety check "no hull-hull
  collision faster than a threshold"), and every hull's *pushing* flag says that it is in
  contact with something in the direction it is trying to move (the autopilot's
  "blocked").
"""

import math
from collections.abc import Sequence

import numpy as np
import pymunk
import pymunk.autogeometry
import pymunk.batch as pb

from shoal.scenario import Scenario
from shoal.wire import Pose

#: sway drag coefficients relative to surge (assumption, docs/parameters.md)
SWAY_DRAG_RATIO = 2.0
#: velocity-loop time constant of the thrust controller (s)
TAU_V = 0.3
#: the largest pymunk substep (s)
MAX_SUBSTEP = 0.05
#: collision categories (shape filters)
CAT_HULL, CAT_ROCK, CAT_WALL = 0b001, 0b010, 0b100
#: collision types
CT_HULL, CT_STATIC = 1, 2
#: static partner index in contact records
STATIC = -1


class Physics:
    """The pymunk space of one world.  Hull index k is vehicle ``ids[k]``."""

    def __init__(self, s: Scenario, poses: Sequence[Pose]):
        v = s.vehicle
        self.ids = [int(p.id) for p in poses]
        self.n = len(self.ids)
        self.mass = v.mass_kg
        self.vmax = v.max_speed
        self.wmax = math.radians(v.yaw_rate_deg_s)
        self.half = (0.5 * v.length_m, 0.5 * v.width_m)
        self.drag_lin = np.array([v.drag_linear, v.drag_linear * SWAY_DRAG_RATIO])
        self.drag_quad = np.array([v.drag_quadratic, v.drag_quadratic * SWAY_DRAG_RATIO])
        self.thrust_max = v.drag_linear * v.max_speed + v.drag_quadratic * v.max_speed ** 2
        self.current = np.asarray(s.world.current, dtype=float)
        self.dt = s.world.dt
        self.substeps = max(1, math.ceil(self.dt / MAX_SUBSTEP - 1e-9))
        self.space = pymunk.Space()
        self.space.iterations = 10
        self.bodies, self.shapes = self._add_hulls(v, poses)
        self._body_index = {b.id: k for k, b in enumerate(self.bodies)}
        self.rocks = self._add_obstacles(s)
        self.walls = self._add_arena(s.world.arena)
        self._buf, self._arb_buf = pb.Buffer(), pb.Buffer()
        self._rec: np.ndarray | None = None
        self._set_buf: pb.Buffer | None = None
        self._batch_layouts()
        self._static_id = self.space.static_body.id
        #: hull pair (a, b) -> max relative speed at first contact; b = 0 for a rock / wall
        self.contact_max: dict[tuple[int, int], float] = {}
        #: contacts that began during the last step: (a, b, relative speed)
        self.new_contacts: list[tuple[int, int, float]] = []
        self._rot = np.empty((self.n, 2, 2))
        self._w3 = np.empty((3, self.n, 2))
        self.pos = np.zeros((self.n, 2))
        self.angle = np.zeros(self.n)
        self.vel = np.zeros((self.n, 2))
        #: hull index -> unit normals pointing from the hull into what it touches
        self.touch: dict[int, list[tuple[float, float]]] = {}
        self._rows = self._hull_rows = np.empty(0, dtype=np.intp)
        self._row_ids = b""
        self._read()

    # ------------------------------------------------------------------ construction
    def _add_hulls(self, v, poses: Sequence[Pose]) -> tuple[list[pymunk.Body], list[pymunk.Shape]]:
        """One box body per vehicle (its own collision group: a hull never hits itself)."""
        bodies: list[pymunk.Body] = []
        shapes: list[pymunk.Shape] = []
        for k, p in enumerate(poses):
            body = pymunk.Body(v.mass_kg, math.inf)
            body.position = (p.x, p.y)
            body.angle = math.radians(p.heading_deg)
            box = pymunk.Poly.create_box(body, (v.length_m, v.width_m))
            box.collision_type = CT_HULL
            box.friction, box.elasticity = 0.3, 0.1
            box.filter = pymunk.ShapeFilter(group=k + 1, categories=CAT_HULL)
            self.space.add(body, box)
            bodies.append(body)
            shapes.append(box)
        return bodies, shapes

    def _batch_layouts(self) -> None:
        """The pymunk.batch fields and layouts the step reads and writes."""
        self._fields_get = pb.BodyFields.BODY_ID | pb.BodyFields.POSITION | \
            pb.BodyFields.ANGLE | pb.BodyFields.VELOCITY
        self._fields_set = pb.BodyFields.FORCE | pb.BodyFields.ANGULAR_VELOCITY
        self._lay_get = pb.get_body_layout(self._fields_get)
        self._lay_set = pb.get_body_layout(self._fields_set)
        self._arb_fields = pb.ArbiterFields.BODY_A_ID | pb.ArbiterFields.BODY_B_ID | \
            pb.ArbiterFields.NORMAL | pb.ArbiterFields.IS_FIRST_CONTACT
        self._lay_arb = pb.get_arbiter_layout(self._arb_fields)
        # layout strides are computed properties in pymunk.batch: read them once
        self._get_stride = self._lay_get.float_stride
        self._arb_strides = (self._lay_arb.int_stride, self._lay_arb.float_stride)

    def _add_obstacles(self, s: Scenario) -> list[pymunk.Shape]:
        out = []
        body = self.space.static_body
        for ob in s.obstacles:
            if ob.circle is not None:
                out.append(pymunk.Circle(body, ob.circle.radius, ob.circle.center))
                continue
            pts = [tuple(map(float, p)) for p in ob.polygon]
            if _signed_area(pts) < 0:
                pts.reverse()
            if _is_convex(pts):
                pieces = [pts]
            else:
                pieces = pymunk.autogeometry.convex_decomposition(pts + [pts[0]], 0.0)
            out.extend(pymunk.Poly(body, [tuple(q) for q in piece[:len(piece) - (piece[0] == piece[-1])]])
                       for piece in pieces)
        for shape in out:
            shape.collision_type = CT_STATIC
            shape.friction, shape.elasticity = 0.5, 0.1
            shape.filter = pymunk.ShapeFilter(categories=CAT_ROCK)
        self.space.add(*out)
        return out

    def _add_arena(self, arena) -> list[pymunk.Shape]:
        (x0, y0), (x1, y1) = arena
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        body = self.space.static_body
        walls = [pymunk.Segment(body, corners[k], corners[(k + 1) % 4], 0.05) for k in range(4)]
        for w in walls:
            w.collision_type = CT_STATIC
            w.friction, w.elasticity = 0.5, 0.1
            w.filter = pymunk.ShapeFilter(categories=CAT_WALL)
        self.space.add(*walls)
        return walls

    # ------------------------------------------------------------------ stepping
    def _read(self) -> None:
        buf = self._buf
        buf.clear()
        pb.get_space_bodies(self.space, self._fields_get, buf)
        f = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._get_stride)
        raw = bytes(buf.int_buf())
        if raw != self._row_ids:
            # the batch also lists the static body; map rows to hull indices once
            ids = np.frombuffer(raw, dtype=np.uintp)
            self._row_ids = raw
            self._rows = np.fromiter((self._body_index.get(int(i), STATIC) for i in ids),
                                     dtype=np.intp, count=len(ids))
            self._hull_rows = np.flatnonzero(self._rows != STATIC)
            self._sel = _as_slices(self._hull_rows, self._rows[self._hull_rows])
        rows, order = self._sel
        o = self._lay_get[pb.BodyFields.POSITION][0]
        self.pos[order] = f[rows, o:o + 2]
        self.angle[order] = f[rows, self._lay_get[pb.BodyFields.ANGLE][0]]
        o = self._lay_get[pb.BodyFields.VELOCITY][0]
        self.vel[order] = f[rows, o:o + 2]

    def forces(self, v_des: np.ndarray) -> np.ndarray:
        """World-frame force on each hull (thrust toward ``v_des`` + drag), thrust-limited.

        In the body frame (surge, sway): drag = -(lin + quad |u|) u on the velocity through
        the water u; thrust = feed-forward of the drag at the wanted water velocity + a
        velocity loop m (v_des - v) / TAU_V, its norm limited to ``thrust_max`` by cutting the
        surge first (the sway keeps the hull on its track across a current)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        rot = self._rot
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, s, -s, c   # world -> body
        w = self._w3
        np.subtract(self.vel, self.current, out=w[0])
        np.subtract(v_des, self.current, out=w[1])
        np.subtract(v_des, self.vel, out=w[2])
        u = np.einsum("nij,knj->kni", rot, w)
        lin, quad = self.drag_lin, self.drag_quad
        thrust = u[1] * (lin + quad * np.abs(u[1])) + (self.mass / TAU_V) * u[2]
        # saturation keeps the sway (holding the track across a current) before the surge
        tmax = self.thrust_max
        sway = np.minimum(np.maximum(thrust[:, 1], -tmax), tmax)
        room = np.sqrt(tmax * tmax - sway * sway)
        thrust[:, 0] = np.minimum(np.maximum(thrust[:, 0], -room), room)
        thrust[:, 1] = sway
        thrust -= u[0] * (lin + quad * np.abs(u[0]))
        return np.einsum("nji,nj->ni", rot, thrust)

    def step(self, v_des: np.ndarray, w_des: np.ndarray) -> None:
        """Advance one ``dt`` with commanded ground velocities (N, 2) and yaw rates (N,)."""
        w = np.minimum(np.maximum(w_des, -self.wmax), self.wmax)
        self.new_contacts = []
        self.touch = {}
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            force = self.forces(v_des)
            rec = self._records()
            rows, order = self._sel
            o = self._lay_set[pb.BodyFields.FORCE][0]
            rec[rows, o:o + 2] = force[order]
            rec[rows, self._lay_set[pb.BodyFields.ANGULAR_VELOCITY][0]] = w[order]
            pb.set_space_bodies(self.space, self._fields_set, self._set_buf)
            vel_before = self.vel.copy()
            self.space.step(h)
            self._contacts(vel_before)
            self._read()

    def _records(self) -> np.ndarray:
        """The (rows, stride) array exported to the batch setter (one per body layout)."""
        if self._rec is None or len(self._rec) != len(self._rows):
            self._rec = np.zeros((len(self._rows), self._lay_set.float_stride))
            self._set_buf = pb.Buffer()
            self._set_buf.set_float_buf(self._rec)
        return self._rec

    def _contacts(self, vel_before: np.ndarray) -> None:
        buf = self._arb_buf
        buf.clear()
        pb.get_space_arbiters(self.space, self._arb_fields, buf)
        ints = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        if not len(ints):
            return
        lay = self._lay_arb
        ints = ints.reshape(-1, self._arb_strides[0])
        fl = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._arb_strides[1])
        ia, ib = lay[pb.ArbiterFields.BODY_A_ID][0], lay[pb.ArbiterFields.BODY_B_ID][0]
        ifc = lay[pb.ArbiterFields.IS_FIRST_CONTACT][0]
        on = lay[pb.ArbiterFields.NORMAL][0]
        for row, frow in zip(ints, fl, strict=True):
            a = self._body_index.get(int(row[ia]), STATIC)
            b = self._body_index.get(int(row[ib]), STATIC)
            if a == STATIC and b == STATIC:
                continue
            nx, ny = float(frow[on]), float(frow[on + 1])
            if a != STATIC:
                self.touch.setdefault(a, []).append((nx, ny))
            if b != STATIC:
                self.touch.setdefault(b, []).append((-nx, -ny))
            if row[ifc]:
                va = vel_before[a] if a != STATIC else 0.0
                vb = vel_before[b] if b != STATIC else 0.0
                speed = float(np.linalg.norm(np.asarray(va) - np.asarray(vb)))
                self._record(a, b, speed)

    def _record(self, a: int, b: int, speed: float) -> None:
        ida = self.ids[a] if a != STATIC else 0
        idb = self.ids[b] if b != STATIC else 0
        key = (min(ida, idb), max(ida, idb)) if ida and idb else (max(ida, idb), 0)
        self.contact_max[key] = max(self.contact_max.get(key, 0.0), speed)
        self.new_contacts.append((*key, speed))

    def pushing(self, heading: np.ndarray, cos_min: float = 0.5) -> np.ndarray:
        """Per hull: touching something within acos(cos_min) of the direction ``heading``
        (rad, N) it is trying to move in."""
        out = np.zeros(self.n, dtype=bool)
        for k, normals in self.touch.items():
            d = (math.cos(heading[k]), math.sin(heading[k]))
            out[k] = any(nx * d[0] + ny * d[1] >= cos_min for nx, ny in normals)
        return out

    def poses(self) -> tuple[Pose, ...]:
        deg = np.degrees(self.angle) % 360.0
        return tuple(Pose(id=i, x=float(x), y=float(y), heading_deg=float(h))
                     for i, (x, y), h in zip(self.ids, self.pos, deg, strict=True))


def _as_slices(rows: np.ndarray, order: np.ndarray):
    """(rows, order) index pair, as plain slices when the batch lists the hulls in order."""
    n = len(rows)
    if n and np.array_equal(order, np.arange(n)) and np.array_equal(rows, rows[0] + np.arange(n)):
        return slice(int(rows[0]), int(rows[0]) + n), slice(None)
    return rows, order


def _signed_area(pts) -> float:
    x = np.array([p[0] for p in pts])
    y = np.array([p[1] for p in pts])
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _is_convex(pts) -> bool:
    p = np.asarray(pts, dtype=float)
    d1 = np.roll(p, -1, axis=0) - p
    d2 = np.roll(d1, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.all(cross >= -1e-12))
