"""summary.json assembled from a synthetic run: every figure recomputes independently."""

import json
import math

import numpy as np
import pytest

from shoal import scenario as sc
from shoal.launch.analysis import summary as sm

REQUIRED = ("scenario", "seed", "controller", "assignment", "converged", "t_cvg_s", "t_lb_s",
            "pattern", "vehicles", "metrics", "traffic", "rtf_achieved", "reaction_lag_ms",
            "processes", "faults", "wall_s")
VEHICLE_KEYS = ("id", "ord", "parent_id", "slot", "start", "final", "distance_m", "hampered",
                "escapes")


def scenario_of(syn):
    return sc.from_dict({"name": "synthetic", "seed": 3, "swarm": {
        "count": syn.n, "positions": [list(syn.start[v]) for v in syn.ids]},
        "pattern": {"d_e": syn.d_e, "phi_e_deg": syn.phi_e_deg}})


def build(syn, world_report=None):
    st = syn.state()
    s = scenario_of(syn)
    procs = [{"name": "router", "pid": 1, "exit_code": 0}]
    return s, st, sm.build(s, st, world_report=world_report or syn.world_report(),
                           processes=procs, wall_s=12.0, run_wall_s=4.0, converged=st.complete(),
                           end_reason="formation complete")


def oracle_errors(out):
    """Table-1 maxima recomputed from the summary's own final poses, parents and axis."""
    v = {x["id"]: x for x in out["vehicles"]}
    a = math.radians(out["pattern"]["axis_deg"])
    fwd = np.array([math.cos(a), math.sin(a)])
    d_e, phi_e = out["pattern"]["d_e"], out["pattern"]["phi_e_deg"]
    rd, rp = [], []
    for x in out["vehicles"]:
        if x["parent_id"] is None:
            continue
        vec = np.array(v[x["parent_id"]]["final"][:2]) - np.array(x["final"][:2])
        d = np.linalg.norm(vec)
        phi = math.degrees(math.acos(np.clip(vec @ fwd / d, -1, 1)))
        rd.append(abs(d - d_e) / d_e)
        rp.append(abs(phi - phi_e) / phi_e)
    return max(rd), max(rp), len(rd)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_summary_metrics_recompute(synthetic, seed):
    syn = synthetic(seed=seed, noise=0.3, axis_deg=30.0 + 50 * seed)
    s, st, out = build(syn)
    assert all(k in out for k in REQUIRED)
    assert all(k in v for v in out["vehicles"] for k in VEHICLE_KEYS)
    json.loads(json.dumps(out))  # JSON-able
    assert out["converged"] and out["t_cvg_s"] == max(syn.arrive_t.values())
    # slots: anchor (vehicle 1) initial truth + the common-frame slot
    for v in out["vehicles"]:
        assert v["ord"] == syn.ord_of[v["id"]]
        assert np.allclose(v["slot"], syn.slot_world[v["id"]], atol=1e-9)
        po = syn.parent[v["ord"]]
        holder = None if po is None else next(i for i, o in syn.ord_of.items() if o == po)
        assert v["parent_id"] == holder
        assert v["slot_error_m"] == pytest.approx(
            np.hypot(*(np.array(v["final"][:2]) - syn.slot_world[v["id"]])))
    d, p, pairs = oracle_errors(out)
    assert pairs == syn.n - 1 == len(out["metrics"]["per_child"])
    assert out["metrics"]["max_rel_distance_error"] == pytest.approx(d, abs=1e-9)
    assert out["metrics"]["max_rel_angle_error"] == pytest.approx(p, abs=1e-9)
    assert d > 0.001  # the perturbation is visible, so the comparison can fail
    # the signed angle: |signed| == unsigned, sign = the side the pattern puts the child
    m = out["metrics"]
    for c in m["per_child"]:
        assert abs(c["phi_re_signed_deg"]) == pytest.approx(c["phi_re_deg"], abs=1e-9)
        assert c["wrong_side"] == (c["phi_re_signed_deg"] < 0)
    assert m["wrong_side_children"] == sum(c["wrong_side"] for c in m["per_child"])
    assert abs(m["max_rel_angle_error_signed"]) == max(
        abs(c["rel_phi_signed"]) for c in m["per_child"])


def test_perfect_formation_has_zero_errors(synthetic):
    _, _, out = build(synthetic(noise=0.0, axis_deg=211.0))
    assert out["metrics"]["max_rel_distance_error"] == pytest.approx(0, abs=1e-9)
    assert out["metrics"]["max_rel_angle_error"] == pytest.approx(0, abs=1e-9)


def test_world_final_poses_take_precedence(synthetic):
    syn = synthetic(noise=0.0)
    rep = syn.world_report()
    moved = {v: (syn.final[v][0] + (0.5 if v == 2 else 0.0), syn.final[v][1], 0.0)
             for v in syn.ids}
    rep["final"] = [[v, *moved[v]] for v in syn.ids]
    _, _, out = build(syn, rep)
    assert out["vehicles"][1]["final"][0] == pytest.approx(moved[2][0])
    assert out["metrics"]["max_rel_distance_error"] == pytest.approx(oracle_errors(out)[0])
    assert out["metrics"]["max_rel_distance_error"] > 0.01


def test_distances_phases_lags_traffic(synthetic):
    syn = synthetic()
    _, st, out = build(syn)
    for v in out["vehicles"]:
        i = v["id"]
        straight = np.hypot(*(np.array(syn.final[i][:2]) - np.array(syn.start[i][:2])))
        assert v["distance_m"] == pytest.approx(straight, rel=1e-9)  # the track is a line
        ph = v["time_per_phase_s"]
        t_end = out["t_end_s"]
        assert sum(ph.values()) == pytest.approx(t_end)
        assert ph["scan"] == pytest.approx(10.0) and ph["share"] == pytest.approx(10.0)
        assert ph["arrived"] == pytest.approx(t_end - syn.arrive_t[i])
        assert v["hampered"] == (i == 1) and v["escapes"] == (1 if i == 1 else 0)
    assert out["vehicles"][0]["time_per_phase_s"]["adwcc"] == pytest.approx(syn.arrive_t[1] - 40)
    assert out["metrics"]["distance_total_m"] == pytest.approx(
        sum(v["distance_m"] for v in out["vehicles"]))
    lags = st.lags()
    assert out["reaction_lag_ms"]["max"] == lags.max() == 7.0  # lag_ms = 1 + id
    assert out["reaction_lag_ms"]["p50"] == pytest.approx(np.percentile(lags, 50))
    tr = out["traffic"]
    assert tr["packets_sent"] == tr["packets_delivered"] + sum(tr["packets_dropped"].values())
    assert out["rtf_achieved"] == pytest.approx(out["t_end_s"] / 4.0)


def test_lower_bound_arithmetic(synthetic):
    from shoal import assign, pattern
    from shoal.ids import VehicleId

    syn = synthetic()
    s, _, out = build(syn)
    parts = out["t_lb_parts"]
    assert parts["scan_s"] == pytest.approx(23 * 15 / s.vehicle.yaw_rate_deg_s)
    # a shared medium (the default): every vehicle's table crosses it, one at a time
    n = s.swarm.count
    assert s.channel.collisions != "none" and parts["tables_on_medium"] == n
    assert parts["table_airtime_s"] == pytest.approx(n * 64 * 8 / 500.0)
    assert out["t_lb_s"] == pytest.approx(parts["scan_s"] + parts["table_airtime_s"]
                                          + parts["bottleneck_longest_leg_m"] / 0.5)
    ids = [VehicleId(v) for v in syn.ids]
    pts = np.array([syn.start[v][:2] for v in syn.ids])
    pat = pattern.make_pattern("pyramid", syn.d_e, syn.phi_e_deg)
    for method in assign.METHODS:  # no assignment has a shorter longest leg
        assert parts["bottleneck_longest_leg_m"] <= assign.plan(ids, pts, pat, method).longest + 1e-9
    assert out["t_cvg_over_t_lb"] == pytest.approx(out["t_cvg_s"] / out["t_lb_s"])


def test_unconverged_run_has_no_t_cvg(synthetic):
    syn = synthetic()
    st = syn.state()
    st.liveliness("shoal/synthetic-1/alive/agent/9", True)  # a live non-member blocks completion
    assert not st.complete()
    out = sm.build(scenario_of(syn), st, world_report=None, processes=[], wall_s=1.0,
                   run_wall_s=1.0, converged=False, end_reason="max_sim_s")
    assert out["converged"] is False and out["t_cvg_s"] is None
    assert out["traffic"]["packets_sent"] is None  # missing world.json is said, not invented
