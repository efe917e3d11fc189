"""Foxglove's well-known schemas in ``run.mcap``: the swarm as a 3D scene, no set-up.

Beside the bus channels (JSON, one per key) the recorder writes, with the foxglove-sdk's
message classes (``foxglove.messages``, protobuf encoding, their own schemas):

* ``/foxglove/tf`` (``foxglove.FrameTransforms``): ``world`` -> ``vehicle<id>`` for every
  vehicle at every Truth sample (the truth rate, ``world.truth_hz``);
* ``/foxglove/hulls`` (``foxglove.SceneUpdate``): one entity ``hull/<id>`` per vehicle in
  its own frame (a box coloured by its phase, a heading arrow and its id); a vehicle's
  entity again whenever its phase changes;
* ``/foxglove/rocks`` (``foxglove.SceneUpdate``): one entity ``rock/<k>`` per scenario
  obstacle in ``world`` (a cylinder for a circle, an outline for a polygon);
* ``/foxglove/plan`` (``foxglove.SceneUpdate``): the agreed pattern's slots and the
  parent links between them (``world``), whenever the plan changes;
* ``/foxglove/log`` (``foxglove.Log``): every world event and fault.

The scene topics are written again every :data:`REPEAT_S` sim seconds, so a seek in
Foxglove finds them.  Log times are sim times, as on the bus channels.
"""

from __future__ import annotations

import json
import math

from shoal import scenario as sc
from shoal import wire
from shoal.launch.view.hub import PHASE_RGB, ROCK_RGB, UNKNOWN_RGB

TOPICS = {"tf": "/foxglove/tf", "hulls": "/foxglove/hulls", "rocks": "/foxglove/rocks",
          "plan": "/foxglove/plan", "log": "/foxglove/log"}
REPEAT_S = 10.0
WORLD = "world"


def _fm():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import foxglove.messages as fm
    return fm


def frame_of(vid: int) -> str:
    return f"vehicle{int(vid)}"


class Scene:
    """Writes the Foxglove topics of one run through an ``mcap.writer.Writer``."""

    def __init__(self, writer, s: sc.Scenario | None):
        fm = self.fm = _fm()
        self.w, self.s = writer, s
        kinds = {"tf": fm.FrameTransforms, "hulls": fm.SceneUpdate, "rocks": fm.SceneUpdate,
                 "plan": fm.SceneUpdate, "log": fm.Log}
        schemas: dict = {}
        self.ch = {}
        for name, cls in kinds.items():
            if cls not in schemas:
                sch = cls.get_schema()
                schemas[cls] = writer.register_schema(sch.name, sch.encoding, sch.data)
            self.ch[name] = writer.register_channel(TOPICS[name], "protobuf", schemas[cls])
        self.count = 0
        self.phase: dict[int, str] = {}
        self.ids: list[int] = []
        self._next_repeat = 0.0
        self._plan_dirty = False
        self._plan = None
        self._state = None
        if s is not None:
            from shoal.launch.analysis.state import RunState

            self._state = RunState("foxglove", s.swarm.count)

    # ------------------------------------------------------------------ in
    def write(self, msg, log_ns: int) -> None:
        """Translate one recorded bus message (most kinds write nothing)."""
        cls = type(msg)
        if cls is wire.Truth:
            self._truth(msg, log_ns)
        elif cls is wire.Status:
            if self._state is not None:
                self._state.feed("", msg)
                self._plan_dirty = True
            if self.phase.get(int(msg.src)) != msg.phase:
                self.phase[int(msg.src)] = msg.phase
                if self.ids:  # that hull alone (the others stay as they are)
                    self._put("hulls", self._hulls(msg.t, [int(msg.src)]), log_ns)
        elif cls is wire.Event:
            self._put("log", self._log(msg), log_ns)

    def _truth(self, msg: wire.Truth, log_ns: int) -> None:
        fm, ts = self.fm, self._ts(msg.t)
        first = not self.ids
        self.ids = [int(p.id) for p in msg.poses]
        self._put("tf", fm.FrameTransforms(transforms=[fm.FrameTransform(
            timestamp=ts, parent_frame_id=WORLD, child_frame_id=frame_of(p.id),
            translation=fm.Vector3(x=p.x, y=p.y, z=0.0), rotation=self._yaw(p.heading_deg))
            for p in msg.poses]), log_ns)
        if self._state is not None:
            self._state.feed("", msg)
        if first or msg.t >= self._next_repeat:
            self._next_repeat = msg.t + REPEAT_S
            self._put("rocks", self._rocks(msg.t), log_ns)
            self._put("hulls", self._hulls(msg.t), log_ns)
            if self._plan is not None:
                self._put("plan", self._plan, log_ns)
        if self._plan_dirty:
            self._plan_dirty = False
            plan = self._plan_update(msg.t)
            if plan is not None:
                self._plan = plan
                self._put("plan", plan, log_ns)

    def _put(self, name: str, m, log_ns: int) -> None:
        self.w.add_message(self.ch[name], log_time=log_ns, publish_time=log_ns,
                           data=m.encode())
        self.count += 1

    # ------------------------------------------------------------------ helpers
    def _ts(self, t: float):
        ns = max(0, int(round(t * 1e9)))
        return self.fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    def _yaw(self, deg: float):
        a = math.radians(deg) / 2
        return self.fm.Quaternion(x=0.0, y=0.0, z=math.sin(a), w=math.cos(a))

    def _colour(self, rgb, a: float = 1.0):
        return self.fm.Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=a)

    def _pose(self, x: float = 0.0, y: float = 0.0, z: float = 0.0, deg: float = 0.0):
        return self.fm.Pose(position=self.fm.Vector3(x=x, y=y, z=z), orientation=self._yaw(deg))

    def _hulls(self, t: float, ids=None):
        """The hull entities of ``ids`` (default: every vehicle)."""
        fm = self.fm
        L, W = (self.s.vehicle.length_m, self.s.vehicle.width_m) if self.s else (0.55, 0.45)
        ents = []
        for vid in self.ids if ids is None else ids:
            phase = self.phase.get(vid, "")
            col = self._colour(PHASE_RGB.get(phase, UNKNOWN_RGB))
            ents.append(fm.SceneEntity(
                timestamp=self._ts(t), frame_id=frame_of(vid), id=f"hull/{vid}",
                frame_locked=True, metadata=[fm.KeyValuePair(key="phase", value=phase)],
                cubes=[fm.CubePrimitive(pose=self._pose(), size=fm.Vector3(x=L, y=W, z=0.3),
                                        color=col)],
                arrows=[fm.ArrowPrimitive(pose=self._pose(z=0.2), shaft_length=0.5,
                                          shaft_diameter=0.06, head_length=0.2,
                                          head_diameter=0.15, color=col)],
                texts=[fm.TextPrimitive(pose=self._pose(z=0.6), billboard=True, font_size=14,
                                        scale_invariant=True, text=f"{vid} {phase}",
                                        color=self._colour((0, 0, 0)))]))
        return fm.SceneUpdate(entities=ents)

    def _rocks(self, t: float):
        fm = self.fm
        col, ents = self._colour(ROCK_RGB), []
        for k, ob in enumerate(self.s.obstacles if self.s else ()):
            ent = {"timestamp": self._ts(t), "frame_id": WORLD, "id": f"rock/{k}"}
            if ob.circle is not None:
                (x, y), r = ob.circle.center, ob.circle.radius
                ent["cylinders"] = [fm.CylinderPrimitive(
                    pose=self._pose(x, y, 0.5), size=fm.Vector3(x=2 * r, y=2 * r, z=1.0),
                    bottom_scale=1.0, top_scale=1.0, color=col)]
            else:
                ent["lines"] = [fm.LinePrimitive(
                    type=fm.LinePrimitiveLineType.LineLoop, pose=self._pose(), thickness=0.15,
                    points=[fm.Point3(x=x, y=y, z=0.0) for x, y in ob.polygon], color=col)]
            ents.append(fm.SceneEntity(**ent))
        return fm.SceneUpdate(entities=ents)

    def _plan_update(self, t: float):
        """The agreed pattern as a SceneUpdate (None if unchanged or not planned yet)."""
        from shoal.launch.analysis.summary import parent_ords, plan_in_world

        st, fm = self._state, self.fm
        if st is None or not st.initial:
            return None
        try:
            ord_of, slot, _axis, members = plan_in_world(st, st.initial, st.final_epoch())
        except Exception:  # a half-formed plan mid-run is no error
            return None
        if not ord_of:
            return None
        key = tuple((v, ord_of[v], round(float(slot[v][0]), 6), round(float(slot[v][1]), 6))
                    for v in sorted(ord_of))
        if key == getattr(self, "_plan_key", None):
            return None
        self._plan_key = key
        vid_of = {o: v for v, o in ord_of.items()}
        parents = parent_ords(self.s, len(members) or len(ord_of))
        xy = {v: (float(slot[v][0]), float(slot[v][1])) for v in ord_of}
        pt = {v: fm.Point3(x=x, y=y, z=0.0) for v, (x, y) in xy.items()}
        link_pts = []
        for v, o in sorted(ord_of.items()):
            if o < len(parents) and parents[o] is not None and parents[o] in vid_of:
                link_pts += [pt[v], pt[vid_of[parents[o]]]]
        grey = self._colour((60, 60, 60), 0.8)
        slots = fm.SceneEntity(timestamp=self._ts(t), frame_id=WORLD, id="plan/slots",
                               cylinders=[fm.CylinderPrimitive(
                                   pose=self._pose(x, y, 0.0),
                                   size=fm.Vector3(x=0.8, y=0.8, z=0.02), bottom_scale=1.0,
                                   top_scale=1.0, color=self._colour((0, 0, 0), 0.25))
                                   for x, y in xy.values()],
                               texts=[fm.TextPrimitive(pose=self._pose(x, y, 0.1),
                                                       billboard=True, font_size=11,
                                                       scale_invariant=True,
                                                       text=f"slot {ord_of[v]} ({v})",
                                                       color=grey)
                                      for v, (x, y) in xy.items()])
        links = fm.SceneEntity(timestamp=self._ts(t), frame_id=WORLD, id="plan/links",
                               lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList,
                                                       pose=self._pose(), thickness=0.05,
                                                       points=link_pts, color=grey)]
                               if link_pts else [])
        return fm.SceneUpdate(entities=[slots, links])

    def _log(self, ev: wire.Event):
        fm = self.fm
        level = fm.LogLevel.Warning if ev.kind.startswith("fault") or ev.kind == "failsafe" \
            else fm.LogLevel.Info
        text = f"{ev.kind} {json.dumps(dict(ev.detail), sort_keys=True)}"
        return fm.Log(timestamp=self._ts(ev.t), level=level, message=text[:2000],
                      name="world", file="", line=0)
