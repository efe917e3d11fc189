"""The in-process runner (launch/inproc/runner.py): determinism, outputs, exit codes, faults."""

import json
from argparse import Namespace

import pytest

from shoal import exitcodes
from shoal import scenario as sc
from shoal.launch.analysis import summary as sm
from shoal.launch.analysis.recorder import read as read_mcap
from shoal.launch.inproc import command as inproc_cmd
from shoal.launch.inproc import runner as inproc
from shoal.launch.inputs import scenarios


def run_inproc(tmp_path, name, *sets, seed=None):
    s, _ = scenarios.load("paper-blender-6", list(sets), seed)
    out = tmp_path / name
    args = Namespace(progress="never", no_record=False)
    code = inproc_cmd.execute(args, s, out, f"{s.name}-{s.seed}")
    return code, json.loads((out / "summary.json").read_text()), out


@pytest.fixture(scope="module")
def twice(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("inproc")
    a = run_inproc(tmp, "a")
    b = run_inproc(tmp, "b")
    return a, b


def test_same_seed_gives_identical_summary_and_recording(twice):
    (ca, sa, da), (cb, sb, db) = twice
    assert ca == cb == 0 and sa["converged"] and sa["mode"] == "inproc"
    assert sa["wall_s"] != sb["wall_s"] or sa["rtf_achieved"] != sb["rtf_achieved"]
    assert json.dumps(sm.without_wall_clock(sa)) == json.dumps(sm.without_wall_clock(sb))
    assert (da / "run.mcap").read_bytes() == (db / "run.mcap").read_bytes()
    for key in sm.WALL_CLOCK_KEYS:  # the excluded keys really are gone, nothing else
        head, *rest = key.split(".")
        assert head in sa
        view = sm.without_wall_clock(sa)
        assert (head not in view) if not rest else (rest[0] not in view[head])


def test_a_different_seed_gives_a_different_run(twice, tmp_path):
    (_, sa, _), _ = twice
    _, sc2, _ = run_inproc(tmp_path, "c", seed=2)
    assert sc2["seed"] == 2
    va, vc = sm.without_wall_clock(sa), sm.without_wall_clock(sc2)
    assert va["traffic"] != vc["traffic"] or va["t_cvg_s"] != vc["t_cvg_s"]
    assert [v["final"] for v in va["vehicles"]] != [v["final"] for v in vc["vehicles"]]


def test_outputs_are_those_of_a_run_and_consistent(twice):
    (_, s, d), _ = twice
    for f in ("scenario.json", "summary.json", "world.json", "run.mcap", "trajectories.png"):
        assert (d / f).stat().st_size > 0, f
    tr = s["traffic"]  # exact accounting of the world's channel, same as in a real run
    assert tr["packets_sent"] == tr["packets_delivered"] + sum(tr["packets_dropped"].values())
    assert tr["in_flight"] == 0 and tr["packets_sent"] > 0
    assert s["members"] == [1, 2, 3, 4, 5, 6] and s["t_cvg_s"] <= s["t_end_s"]
    assert s["t_cvg_s"] >= s["t_lb_s"] > 0
    assert sorted(v["ord"] for v in s["vehicles"]) == list(range(6))
    # the recording holds every message the run state counted, on the real keys
    topics, raw = {}, 0
    for topic, msg, _, _ in read_mcap(d / "run.mcap"):
        if topic == "raw":  # did not decode (as on the bus): counted, never fed
            raw += 1
            continue
        topics[type(msg).__name__] = topics.get(type(msg).__name__, 0) + 1
        assert topic.startswith(f"shoal/{s['run']}/")
    assert topics == s["messages"]
    world = json.loads((d / "world.json").read_text())
    assert raw == s["recorder"]["raw"] == sum(world["bus_invalid"].values())
    assert s["reaction_lag_ms"]["n"] > 0 and s["reaction_lag_ms"]["max"] > 0


def test_not_converged_by_max_sim_s_is_exit_3(tmp_path):
    code, s, _ = run_inproc(tmp_path, "short", "run.max_sim_s=30")
    assert code == exitcodes.NOT_CONVERGED and not s["converged"] and s["t_cvg_s"] is None
    assert s["end_reason"].startswith("max_sim_s") and abs(s["t_end_s"] - 30.0) < 1e-6


def test_a_killed_vehicle_is_dropped_and_the_swarm_rebuilds(tmp_path):
    s, _ = scenarios.load("paper-blender-6", ["strategy.heartbeat_s=5",
                                              "strategy.lost_after_s=20"])
    d = sc.to_dict(s)
    d["faults"] = [{"at_s": 60.0, "kind": "kill", "vehicle": 3}]
    s = sc.from_dict(d)
    r = inproc.InprocRun(s, "kill-1", None, record=False)
    assert r.run()
    assert r.process_faults == [{"t": pytest.approx(60.0), "kind": "kill", "vehicle": 3}]
    final = r.state.final_epoch()
    members = {int(m) for m in r.state.vehicles[1].latest.members}
    assert final is not None and members == {1, 2, 4, 5, 6}
    assert r.state.vehicles[3].latest.t <= 60.0 + 1e-9  # the dead one said nothing after
