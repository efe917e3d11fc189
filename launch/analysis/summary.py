"""``DIR/summary.json``: the outputs-of-a-run contract (docs/design.md "Outputs of a run").

Assembled from what the launcher observed on the bus (:class:`shoal.launch.analysis.state.RunState`:
ground truth, statuses), the world's own report (``DIR/world.json``: traffic accounting)
and the supervisor's process records.  Positions are ground truth in the world frame.

* A vehicle's slot in the world frame is the anchor's (lowest member id) truth position
  when the plan's tables were taken plus ``Status.slot`` (common frame, compass-aligned
  axes, origin at the anchor).  For the first epoch that is the anchor's initial pose
  (vehicles scan in place); for a later epoch its truth position when the epoch began.
* Table-1 metrics (paper Fig. 7, Table 1) come from ``shoal.metrics.formation_errors`` on the
  FINAL truth poses; ``parent_id`` is the vehicle holding the parent slot (parent ord from
  ``shoal.pattern.make_pattern(...).slots(n).parent``).
* ``t_lb`` (docs/design.md §9) = one 360-degree scan at the yaw rate + the airtime of one
  neighbour table + the bottleneck-optimal longest leg (``shoal.assign.plan(...,
  "bottleneck")`` on the true initial positions) at full speed.  A neighbour table is
  counted as ONE full acoustic packet (``channel.max_packet_bytes``): the smallest a table
  can cost when it does not fit in less, so the bound stays a lower bound.  On a shared
  medium (``channel.collisions`` not "none") the N tables cross ONE medium, one at a time
  (two overlapping arrivals are lost at a receiver that needs both), so the term is N such
  packets' airtime (docs/metrics.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import numpy as np

from shoal import metrics, pattern, plugins
from shoal import scenario as sc
from shoal.ids import VehicleId, vehicle_ids
from shoal.launch.analysis.state import RunState

SUMMARY_VERSION = 1
#: keys (dotted for nested ones) whose values depend on the wall clock or the machine, not
#: on the scenario and seed: everything else of an in-process run is reproducible bit for
#: bit (docs/scaling.md); :func:`without_wall_clock` drops them
WALL_CLOCK_KEYS = ("wall_s", "rtf_achieved", "reaction_lag_ms", "processes", "cpu_s",
                   "world.wall_s", "world.rtf_achieved", "world.sync")


def _pose_list(p) -> list[float]:
    return [float(p[0]), float(p[1]), float(p[2])]


def initial_poses(s: sc.Scenario, state: RunState) -> dict[int, tuple[float, float, float]]:
    """Initial truth poses: the first truth sample, else the scenario's spawn."""
    if state.initial:
        return dict(state.initial)
    from shoal import spawn

    return {int(p.id): (p.x, p.y, p.heading_deg) for p in spawn.initial_poses(s)}


def final_poses(state: RunState, initial: dict,
                world_report: dict | None = None) -> dict[int, tuple[float, float, float]]:
    """Final truth poses: the world's own last poses (world.json), else the last truth sample."""
    rows = (world_report or {}).get("final")
    if rows:
        return {int(r[0]): (float(r[1]), float(r[2]), float(r[3])) for r in rows}
    if state.latest_truth is None:
        return dict(initial)
    return {int(p.id): (p.x, p.y, p.heading_deg) for p in state.latest_truth.poses}


def lower_bound(s: sc.Scenario, initial: dict) -> tuple[float, dict]:
    """``t_lb`` and its parts (see the module docstring)."""
    from shoal import assign

    ids = [VehicleId(i) for i in sorted(initial)]
    pts = np.array([initial[i][:2] for i in ids], float)
    longest = float(assign.plan(ids, pts, pattern_of(s), "bottleneck").longest)
    scan_s = float(metrics.scan_time(s.vehicle.yaw_rate_deg_s))
    tables = s.swarm.count if s.channel.collisions != "none" else 1
    table_bytes = int(s.channel.max_packet_bytes) * tables
    t_lb = float(metrics.t_lower_bound(
        scan_s=scan_s, table_bytes=table_bytes, bitrate_bps=s.channel.bitrate_bps,
        longest_leg_m=longest, v_max=s.vehicle.max_speed))
    return t_lb, {"scan_s": scan_s, "table_bytes": table_bytes, "tables_on_medium": tables,
                  "table_airtime_s": table_bytes * 8 / s.channel.bitrate_bps,
                  "bottleneck_longest_leg_m": longest,
                  "leg_s": longest / s.vehicle.max_speed}


def plan_in_world(state: RunState, initial: dict, epoch: int | None):
    """(ord_of, slot_world, axis_deg, members) of the final epoch's plan."""
    if epoch is None:
        return {}, {}, None, []
    plan = state.plan_of_epoch(epoch)
    if not plan:
        return {}, {}, None, []
    any_status = next(iter(plan.values()))
    members = sorted({int(m) for m in any_status.members} | set(plan))
    anchor = min(members)
    first_epoch = min(state.epoch_start) if state.epoch_start else epoch
    if epoch == first_epoch or anchor not in state.tracks:
        origin = np.array(initial[anchor][:2], float)
    else:
        origin = np.array(state.position_at(anchor, state.epoch_start[epoch]), float)
    ord_of = {vid: int(st.ord) for vid, st in plan.items()}
    slot_world = {vid: origin + np.array(st.slot, float) for vid, st in plan.items()}
    axis = next((st.axis_deg for st in plan.values() if st.axis_deg is not None), None)
    return ord_of, slot_world, axis, members


def pattern_of(s: sc.Scenario):
    """The scenario's pattern: the pyramid, or its plugin (:mod:`shoal.plugins`)."""
    if s.pattern.kind == "pyramid":
        return pattern.make_pattern(s.pattern.kind, s.pattern.d_e, s.pattern.phi_e_deg)
    return plugins.resolve(s).pattern


def parent_ords(s: sc.Scenario, n: int) -> tuple[int | None, ...]:
    return tuple(pattern_of(s).slots(n).parent)


def _fit_errors(s, final, ord_of, n: int) -> tuple[dict, list[dict]]:
    """A pattern that is not the pyramid and has no ``formation_errors`` of its own: slot
    errors after a rigid fit (:func:`shoal.metrics.fitted_slot_errors`); Table 1's keys are
    None (they are the pyramid's)."""
    held = {VehicleId(v): o for v, o in ord_of.items() if v in final}
    n = max(n, max(held.values(), default=-1) + 1)
    fit = metrics.fitted_slot_errors({v: final[v][:2] for v in held}, held,
                                     pattern_of(s).slots(n).xy)
    return {"max_rel_distance_error": None, "max_rel_angle_error": None,
            "max_rel_angle_error_signed": None, "wrong_side_children": None,
            "fit_slot_error_max_m": fit.max_m, "fit_slot_error_mean_m": fit.mean_m,
            "fit_slot_error_rms_m": fit.rms_m,
            "fit_slot_error_max_rel": fit.max_m / s.pattern.d_e, "fit_axis_deg": fit.axis_deg,
            "fit_per_vehicle_m": {str(int(v)): e for v, e in fit.per_vehicle.items()}}, []


def _errors(s, final, ord_of, parents, axis) -> tuple[dict, list[dict]]:
    if ord_of and s.pattern.kind != "pyramid":
        own = getattr(pattern_of(s), "formation_errors", None)
        if own is None:
            return _fit_errors(s, final, ord_of, len(parents))
        err, per = own({v: final[v][:2] for v in ord_of if v in final},
                       {v: o for v, o in ord_of.items() if v in final}, axis)
        return dict(err), list(per)
    if not ord_of or axis is None:
        return {"max_rel_distance_error": None, "max_rel_angle_error": None,
                "max_rel_angle_error_signed": None, "wrong_side_children": None}, []
    fe = metrics.formation_errors(
        {VehicleId(v): final[v][:2] for v in ord_of if v in final},
        {VehicleId(v): o for v, o in ord_of.items() if v in final},
        parents, float(axis), s.pattern.d_e, s.pattern.phi_e_deg)
    per_child = [{"id": int(c.id), "parent_id": int(c.parent_id), "d_re": float(c.d_re),
                  "phi_re_deg": float(c.phi_re_deg), "rel_d": float(c.rel_d),
                  "rel_phi": float(c.rel_phi), "phi_re_signed_deg": float(c.phi_re_signed_deg),
                  "rel_phi_signed": float(c.rel_phi_signed), "wrong_side": bool(c.wrong_side)}
                 for c in fe.per_child]
    signed = [c.rel_phi_signed for c in fe.per_child]
    return {"max_rel_distance_error": float(fe.max_rel_distance_error),
            "max_rel_angle_error": float(fe.max_rel_angle_error),
            "max_rel_angle_error_signed": float(max(signed, key=abs)) if signed else 0.0,
            "wrong_side_children": int(fe.wrong_side)}, per_child


def live_errors(s: sc.Scenario, state: RunState) -> tuple[float, float] | None:
    """Current Table-1 maxima (a generic pattern: the fitted slot error / d_e, None)."""
    out = _live(s, state)
    if out is None or s.pattern.kind == "pyramid":
        return out
    err = out[0]
    return err.get("fit_slot_error_max_rel"), None


def _live(s: sc.Scenario, state: RunState):
    """Current Table-1 maxima from the latest truth and the plan the vehicles report."""
    if state.latest_truth is None or not state.initial:
        return None
    ord_of, _, axis, members = plan_in_world(state, state.initial, state.final_epoch())
    if not ord_of or axis is None:
        return None
    final = {int(p.id): (p.x, p.y, p.heading_deg) for p in state.latest_truth.poses}
    err, _ = _errors(s, final, ord_of, parent_ords(s, len(members) or len(ord_of)), axis)
    if s.pattern.kind != "pyramid":
        return err, None
    return err["max_rel_distance_error"], err["max_rel_angle_error"]


def traffic(world_report: dict | None) -> dict:
    """The channel's accounting from ``world.json`` (whatever the world's report calls it)."""
    if not world_report:
        return {"packets_sent": None, "packets_delivered": None, "packets_dropped": {},
                "bytes_sent": None, "source": "missing world.json"}
    for key in ("traffic", "channel", "accounting"):
        acc = world_report.get(key)
        if isinstance(acc, dict) and "packets_sent" in acc:
            return dict(acc)
    return {"packets_sent": None, "packets_delivered": None, "packets_dropped": {},
            "bytes_sent": None, "source": "no accounting in world.json"}


def _percentiles(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"p50": None, "p95": None, "max": None, "n": 0}
    return {"p50": float(np.percentile(x, 50)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max()), "n": int(x.size)}


def _phase_stats(durations: dict[int, dict[str, float]]) -> dict:
    phases = sorted({p for d in durations.values() for p in d})
    out = {}
    for p in phases:
        # by vehicle id: the order vehicles first reported differs between the modes
        vals = np.array([durations[v].get(p, 0.0) for v in sorted(durations)], float)
        out[p] = {"mean": float(vals.mean()), "max": float(vals.max())}
    return out


def applied_faults(state: RunState) -> list[dict]:
    """Every fault applied (or refused) with its sim time, from ``world/event``: the
    world's channel / camera / compass faults and the launcher's process faults
    (``source: launcher``); ``event`` is ``fault`` or ``fault-rejected``.  Other events
    (``vanished`` processes) are listed with their own ``event`` name."""
    return sorted(({"t": e.t, **e.detail, "event": e.kind} for e in state.events
                   if e.kind not in ("start", "stop")), key=lambda f: f["t"])


def build(s: sc.Scenario, state: RunState, *, world_report: dict | None, processes: list[dict],
          wall_s: float, run_wall_s: float, converged: bool, end_reason: str,
          extra: dict | None = None) -> dict:
    """The summary dict (JSON-able)."""
    initial = initial_poses(s, state)
    final = final_poses(state, initial, world_report)
    epoch = state.final_epoch()
    ord_of, slot_world, axis, members = plan_in_world(state, initial, epoch)
    parents = parent_ords(s, len(members) or len(ord_of)) if ord_of else ()
    err, per_child = _errors(s, final, ord_of, parents, axis)
    # the world's own last time (world.json): the last Clock seen may be up to 1 / truth_hz
    # earlier, and how much earlier depends on when the run stopped (docs/sync.md)
    t_end = max(state.t, float((world_report or {}).get("sim_s") or 0.0))
    durations = state.phase_durations(t_end)
    try:
        t_lb, lb_parts = lower_bound(s, initial)
    except (ImportError, ValueError) as e:  # say so; never lose the rest of the summary
        t_lb, lb_parts = None, {"error": f"{type(e).__name__}: {e}"}
    t_cvg = state.t_cvg() if converged else None
    vehicles = _vehicles(s, state, world_report, initial, final, (ord_of, slot_world, parents),
                         epoch, durations)
    out = {
        "version": SUMMARY_VERSION,
        "scenario": sc.to_dict(s),
        "seed": s.seed,
        "controller": s.strategy.controller,
        "assignment": s.strategy.assignment,
        "converged": bool(converged),
        "end_reason": end_reason,
        "t_end_s": t_end,
        "t_cvg_s": t_cvg,
        "t_lb_s": t_lb,
        "t_lb_parts": lb_parts,
        "t_cvg_over_t_lb": (t_cvg / t_lb) if t_cvg is not None and t_lb else None,
        "epoch": epoch,
        "members": members,
        "pattern": {"kind": s.pattern.kind, "d_e": s.pattern.d_e,
                    "phi_e_deg": s.pattern.phi_e_deg, "axis_deg": axis},
        "vehicles": vehicles,
        "metrics": _metrics(err, per_child, vehicles, durations),
        "traffic": traffic(world_report),
        "rtf_target": s.run.rtf,
        "rtf_achieved": (t_end / run_wall_s) if run_wall_s > 0 else None,
        "reaction_lag_ms": _percentiles(state.lags()),
        "processes": processes,
        "faults": applied_faults(state),
        "faults_planned": [msgspec.to_builtins(f) for f in s.faults],
        "wall_s": wall_s,
        "messages": dict(state.by_kind),
    }
    if world_report is not None:
        out["world"] = {k: world_report[k] for k in WORLD_KEYS if k in world_report}
    if extra:
        out.update(extra)
    return out


#: the world report's keys summary.json repeats under "world"
WORLD_KEYS = ("rtf_achieved", "wall_s", "sim_s", "stop_reason", "drops",
              "max_hull_contact_speed", "camera", "accepted", "sync")


def _vehicles(s, state, world_report, initial, final, plan, epoch, durations) -> list[dict]:
    """summary.json "vehicles": one row per vehicle id (``plan``: ord_of, slot_world, parents)."""
    ord_of, slot_world, parents = plan
    vid_of_ord = {o: v for v, o in ord_of.items()}
    tracks = {VehicleId(v): state.track_array(v)[:, 1:3] for v in state.tracks}
    dist = {int(k): float(d) for k, d in metrics.distances_travelled(tracks).items()} \
        if tracks else {}
    vehicles = []
    for vid in (int(v) for v in vehicle_ids(s.swarm.count)):
        log = state.vehicles.get(vid)
        latest = log.latest if log else None
        o = ord_of.get(vid)
        parent_ord = parents[o] if o is not None and o < len(parents) else None
        slot = slot_world.get(vid)
        fin = final.get(vid)
        vehicles.append({
            "id": vid, "ord": o,
            "parent_id": vid_of_ord.get(parent_ord) if parent_ord is not None else None,
            "slot": [float(slot[0]), float(slot[1])] if slot is not None
            else None,
            "start": _pose_list(initial[vid]) if vid in initial else None,
            "final": _pose_list(fin) if fin is not None else None,
            "slot_error_m": float(np.hypot(*(np.array(fin[:2]) - slot)))
            if slot is not None and fin is not None else None,
            "distance_m": dist.get(vid, 0.0),
            "distance_world_m": (world_report or {}).get("distance_m", {}).get(str(vid)),
            "hampered": bool(log.hampered_ever) if log else False,
            "escapes": int(latest.escapes) if latest else 0,
            "loops": int(latest.loops) if latest else 0,
            "phase": latest.phase if latest else None,
            "epoch": int(latest.epoch) if latest else None,
            "arrived_t_s": log.arrived_t.get(epoch) if log and epoch is not None else None,
            "time_per_phase_s": durations.get(vid, {}),
            "counters": dict(latest.counters) if latest else {},
        })
    return vehicles


def _metrics(err: dict, per_child: list[dict], vehicles: list[dict], durations: dict) -> dict:
    """summary.json "metrics": the paper's errors and the distances, phases, hampered."""
    slot_err = [v["slot_error_m"] for v in vehicles if v["slot_error_m"] is not None]
    distances = [v["distance_m"] for v in vehicles]
    return {
        **err,
        "per_child": per_child,
        "distance_total_m": float(sum(distances)),
        "distance_longest_m": float(max(distances)) if distances else 0.0,
        "slot_error_max_m": float(max(slot_err)) if slot_err else None,
        "time_per_phase_s": _phase_stats(durations),
        "hampered": sum(v["hampered"] for v in vehicles),
        "escapes": sum(v["escapes"] for v in vehicles),
    }


def assemble(s: sc.Scenario, state: RunState, *, world_report: dict | None,
             processes: list[dict], wall_s: float, run_wall_s: float, converged: bool,
             end_reason: str, run: str, failure: str | None, cpu_s: dict | None,
             recorder: dict | None, reaction_lag_ms: dict | None = None,
             mode: str = "processes") -> dict:
    """The summary.json of one run, multi-process (``shoal run``) or in-process
    (``--inproc``): both paths go through here, so both have the same keys.

    ``reaction_lag_ms`` replaces the Status-based lag percentiles (the in-process runner
    measures its handle calls instead); ``mode`` is "processes" or "inproc".
    """
    out = build(s, state, world_report=world_report, processes=processes, wall_s=wall_s,
                run_wall_s=run_wall_s, converged=converged, end_reason=end_reason,
                extra={"run": run, "failure": failure, "cpu_s": cpu_s, "recorder": recorder,
                       "mode": mode})
    if reaction_lag_ms is not None:
        out["reaction_lag_ms"] = reaction_lag_ms
    return out


def without_wall_clock(summary: dict) -> dict:
    """A copy of ``summary`` without :data:`WALL_CLOCK_KEYS` (what must be reproducible)."""
    out = json.loads(json.dumps(summary, default=_default))
    for key in WALL_CLOCK_KEYS:
        *path, last = key.split(".")
        node = out
        for p in path:
            node = node.get(p) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def write(path: Path, summary: dict) -> None:
    Path(path).write_text(json.dumps(summary, indent=1, default=_default) + "\n")


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def read(path: Path) -> dict:
    return json.loads(Path(path).read_text())
