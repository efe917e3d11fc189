"""Run metrics (docs/design.md §9; paper Fig. 7 and Table 1).

* :func:`formation_errors` — for every child and the vehicle holding its parent slot, the
  achieved distance ``d_re`` and angle ``phi_re`` and the paper's ratios
  ``(d_re - d_e) / d_e``, ``(phi_re - phi_e) / phi_e``; their maxima in absolute value are
  Table 1's rows.  ``phi_re`` is the unsigned angle of ``p_parent - p_child`` off the
  pattern's forward axis (+y of the pattern frame), so right-front and left-front parents
  both ideally give ``phi_e``.  That fold hides a child on the wrong side of its parent's
  axis (its parent at its left-front where the pattern puts it at its right-front, or the
  reverse): ``phi_re_signed_deg`` is ``phi_re`` with the sign of the side the child is on
  (+ the pattern's side, - the other), ``rel_phi_signed`` its ratio
  ``(phi_re_signed - phi_e) / phi_e`` (below -1 on the wrong side), and ``wrong_side``
  flags such a child.  The axis is the one fixed at plan time (``axis="plan"``,
  default) or the formation's own best-fit axis (``axis="fitted"``); docs/metrics.md says
  why the plan axis is the paper's.
* :func:`fitted_slot_errors` — the error of a pattern that is not the pyramid (a plugin,
  docs/plugins.md): every vehicle's distance to its slot after the rigid motion (rotation +
  translation, no scale, no reflection) that best fits the pattern's slots onto the final
  positions (least squares, Kabsch); a perfect formation anywhere, in any heading, scores 0.
* :func:`distances_travelled` — polyline lengths.
* :func:`t_lower_bound`, :func:`scan_time` — the floor no run can beat (docs/design.md §9).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from shoal.ids import VehicleId

AXIS_MODES = ("plan", "fitted")


@dataclass(frozen=True)
class ChildError:
    """One child/parent pair: achieved distance (m) and angle (deg), and relative errors."""

    id: VehicleId
    parent_id: VehicleId
    d_re: float
    phi_re_deg: float
    rel_d: float
    rel_phi: float
    phi_re_signed_deg: float = 0.0
    rel_phi_signed: float = 0.0
    wrong_side: bool = False


@dataclass(frozen=True)
class FormationErrors:
    """Per-child errors and Table 1's maxima of ``|rel_d|`` and ``|rel_phi|`` (0 with no
    pair); ``pairs`` counts the measured pairs, ``axis_deg`` is the axis angles were taken
    against (world frame, degrees)."""

    per_child: tuple[ChildError, ...]
    max_rel_distance_error: float
    max_rel_angle_error: float
    mean_abs_rel_distance_error: float = 0.0
    mean_abs_rel_angle_error: float = 0.0
    pairs: int = 0
    axis_deg: float = 90.0
    #: children on the wrong side of their parent's axis (module doc)
    wrong_side: int = 0


def _rot(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def ideal_vectors(parent_ord: Sequence[int | None], d_e: float, phi_e_deg: float) -> np.ndarray:
    """Ideal ``p_parent - p_child`` per ord in the pattern frame (+y forward, +x right);
    NaN for the leader.  A parent's first child (lowest ord) has it at its right-front
    ``(+d sin phi, d cos phi)``; a second child is the right end of its layer and has it at
    its left-front ``(-d sin phi, d cos phi)`` (docs/design.md §4)."""
    s, c = d_e * math.sin(math.radians(phi_e_deg)), d_e * math.cos(math.radians(phi_e_deg))
    out = np.full((len(parent_ord), 2), np.nan)
    seen: dict[int, int] = {}
    for o, par in enumerate(parent_ord):
        if par is None:
            continue
        rank = seen.get(par, 0)
        seen[par] = rank + 1
        out[o] = (s if rank == 0 else -s, c)
    return out


def _check(ord_of, parent_ord, final_xy, d_e, phi_e_deg, axis) -> dict[int, VehicleId]:
    if not (math.isfinite(d_e) and d_e > 0):
        raise ValueError(f"d_e must be positive, got {d_e}")
    if not 0 < phi_e_deg < 90:
        raise ValueError(f"phi_e_deg must lie in (0, 90), got {phi_e_deg}")
    if axis not in AXIS_MODES:
        raise ValueError(f"axis must be one of {AXIS_MODES}, got {axis!r}")
    holder: dict[int, VehicleId] = {}
    for vid, o in ord_of.items():
        if o is None:
            continue
        if not 0 <= int(o) < len(parent_ord):
            raise ValueError(f"vehicle {vid}: ord {o} outside the {len(parent_ord)} slots")
        if int(o) in holder:
            raise ValueError(f"ord {o} held by both {holder[int(o)]} and {vid}")
        if vid not in final_xy or not np.all(np.isfinite(final_xy[vid])):
            raise ValueError(f"vehicle {vid} holds ord {o} but has no finite final position")
        holder[int(o)] = vid
    return holder


def formation_errors(final_xy: Mapping[VehicleId, tuple[float, float]],
                     ord_of: Mapping[VehicleId, int | None], parent_ord: Sequence[int | None],
                     axis_deg: float, d_e: float, phi_e_deg: float, *,
                     axis: str = "plan") -> FormationErrors:
    """Relative distance and angle errors of every child whose parent slot is held (Fig. 7).

    ``axis_deg``: world direction of the pattern's +y at plan time.  ``axis="fitted"``
    measures angles against ``axis_deg`` turned by the rotation that best aligns the ideal
    child->parent vectors with the achieved ones (least squares), so a formation that is
    perfect but rotated scores zero.  Vehicles without an ord, or whose parent slot nobody
    holds, are skipped.
    """
    holder = _check(ord_of, parent_ord, final_xy, d_e, phi_e_deg, axis)
    kids = sorted(o for o in holder if parent_ord[o] is not None and parent_ord[o] in holder)
    xy = {o: np.asarray(final_xy[holder[o]], dtype=float) for o in holder}
    got = np.array([xy[parent_ord[o]] - xy[o] for o in kids]).reshape(-1, 2)
    used = float(axis_deg)
    if axis == "fitted" and len(kids):
        want = ideal_vectors(parent_ord, d_e, phi_e_deg)[kids] @ _rot(axis_deg - 90.0).T
        cross = float(np.sum(want[:, 0] * got[:, 1] - want[:, 1] * got[:, 0]))
        used += math.degrees(math.atan2(cross, float(np.sum(want * got))))
    fwd = np.array([math.cos(math.radians(used)), math.sin(math.radians(used))])
    d_re = np.hypot(got[:, 0], got[:, 1])
    cosang = np.divide(got @ fwd, d_re, out=np.ones_like(d_re), where=d_re > 0)
    phi_re = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    rel_d, rel_phi = (d_re - d_e) / d_e, (phi_re - phi_e_deg) / phi_e_deg
    side = _sides(got, used, ideal_vectors(parent_ord, d_e, phi_e_deg)[kids])
    signed = phi_re * side
    rel_signed = (signed - phi_e_deg) / phi_e_deg
    per = tuple(ChildError(holder[o], holder[parent_ord[o]], float(a), float(b), float(c),
                           float(d), float(e), float(f), bool(g < 0))
                for o, a, b, c, d, e, f, g in zip(kids, d_re, phi_re, rel_d, rel_phi, signed,
                                                  rel_signed, side, strict=True))

    def stat(f, v):
        return float(f(np.abs(v))) if len(v) else 0.0

    return FormationErrors(per_child=per, max_rel_distance_error=stat(np.max, rel_d),
                           max_rel_angle_error=stat(np.max, rel_phi),
                           mean_abs_rel_distance_error=stat(np.mean, rel_d),
                           mean_abs_rel_angle_error=stat(np.mean, rel_phi),
                           pairs=len(kids), axis_deg=used,
                           wrong_side=int(sum(c.wrong_side for c in per)))


def _sides(got: np.ndarray, axis_deg: float, ideal: np.ndarray) -> np.ndarray:
    """+1 where ``p_parent - p_child`` (world, (K, 2)) lies on the side of the axis the
    pattern puts it (``ideal``, pattern frame: the sign of its x), -1 on the other; a
    vector exactly on the axis counts as the pattern's side."""
    a = math.radians(axis_deg)
    lateral = got @ np.array([math.sin(a), -math.cos(a)])  # the pattern's +x in the world
    want = np.sign(ideal[:, 0]).reshape(-1) if len(ideal) else np.zeros(0)
    return np.where(lateral * want < 0, -1.0, 1.0)


@dataclass(frozen=True)
class FitErrors:
    """Slot errors after a rigid fit (m): per vehicle, their max, mean and RMS, and the
    fitted rotation of the pattern frame's +y in the world (deg)."""

    per_vehicle: dict[VehicleId, float]
    max_m: float
    mean_m: float
    rms_m: float
    axis_deg: float


def fitted_slot_errors(final_xy: Mapping[VehicleId, tuple[float, float]],
                       ord_of: Mapping[VehicleId, int | None], slots_xy: np.ndarray
                       ) -> FitErrors:
    """Distances of every vehicle holding an ord to its slot (``slots_xy`` row = ord, the
    pattern frame) after the best rigid motion of the slots onto the final positions
    (module doc).  Vehicles without an ord are skipped; one vehicle fits exactly."""
    slots = np.asarray(slots_xy, dtype=float).reshape(-1, 2)
    holder = {int(o): vid for vid, o in ord_of.items() if o is not None}
    if len(holder) != sum(o is not None for o in ord_of.values()):
        raise ValueError("an ord is held by two vehicles")
    vids = [holder[o] for o in sorted(holder)]
    if any(not 0 <= o < len(slots) for o in holder):
        raise ValueError(f"an ord outside the {len(slots)} slots")
    if not vids:
        return FitErrors({}, 0.0, 0.0, 0.0, 90.0)
    p = np.array([final_xy[v] for v in vids], dtype=float).reshape(-1, 2)
    q = slots[sorted(holder)]
    if not np.isfinite(p).all():
        raise ValueError("a non-finite final position")
    pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
    # 2-D Kabsch: the angle maximising sum <R q, p>
    ang = math.atan2(float(np.sum(qc[:, 0] * pc[:, 1] - qc[:, 1] * pc[:, 0])),
                     float(np.sum(qc * pc)))
    fit = qc @ _rot(math.degrees(ang)).T + p.mean(axis=0)
    d = np.hypot(*(fit - p).T)
    return FitErrors({v: float(e) for v, e in zip(vids, d, strict=True)}, float(d.max()),
                     float(d.mean()), float(np.sqrt(np.mean(d**2))),
                     (90.0 + math.degrees(ang)) % 360.0)


def distances_travelled(tracks: Mapping[VehicleId, np.ndarray]) -> dict[VehicleId, float]:
    """Length of each (T, 2) polyline (0 for T < 2); ValueError on a bad shape or NaN."""
    out: dict[VehicleId, float] = {}
    for vid, tr in tracks.items():
        a = np.asarray(tr, dtype=float)
        if a.ndim != 2 or a.shape[1] < 2 or not np.all(np.isfinite(a[:, :2])):
            raise ValueError(f"track of {vid}: need a finite (T, 2) array, got shape {a.shape}")
        out[vid] = float(np.sum(np.hypot(*np.diff(a[:, :2], axis=0).T))) if len(a) > 1 else 0.0
    return out


def _nonneg(**kw: float) -> None:
    for k, v in kw.items():
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{k} must be a finite number >= 0, got {v}")


def _pos(**kw: float) -> None:
    for k, v in kw.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{k} must be a finite number > 0, got {v}")


def t_lower_bound(*, scan_s: float, table_bytes: int, bitrate_bps: float, longest_leg_m: float,
                  v_max: float) -> float:
    """``t_lb`` = one 360-degree scan + one neighbour table's airtime + longest leg at full
    speed (docs/design.md §9: the bottleneck-optimal longest leg, so no assignment does better)."""
    _nonneg(scan_s=scan_s, table_bytes=table_bytes, longest_leg_m=longest_leg_m)
    _pos(bitrate_bps=bitrate_bps, v_max=v_max)
    return scan_s + 8.0 * table_bytes / bitrate_bps + longest_leg_m / v_max


def scan_time(yaw_rate_deg_s: float, step_deg: float = 15.0, frame_s: float = 0.0) -> float:
    """Least time of one scan (Alg. 1 lines 1-3, Alg. 2 lines 4-6): ``n = ceil(360 / step)``
    frames (24 at 15 deg) and the ``n - 1`` turns between them at full yaw rate; a
    lower bound (it ignores yaw acceleration and a first turn to the scan's start)."""
    _pos(yaw_rate_deg_s=yaw_rate_deg_s, step_deg=step_deg)
    _nonneg(frame_s=frame_s)
    if step_deg > 360:
        raise ValueError(f"step_deg must be at most 360, got {step_deg}")
    n = math.ceil(360.0 / step_deg - 1e-9)
    return (n - 1) * step_deg / yaw_rate_deg_s + n * frame_s
