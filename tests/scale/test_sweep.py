"""``shoal sweep``: results.csv, resumability, failures recorded, scaled scenarios, report."""

import csv
import json
import math
import sys

import pytest

from shoal import scenario as sc
from shoal.launch import cli
from shoal.launch.analysis import results
from shoal.launch.experiments import grid, scaling, sweep
from shoal.launch.inputs import scenarios
from shoal.vehicle import acoustic as ac

BASE = ["paper-blender-6", "--count", "4", "--inproc", "--no-record", "--progress", "never"]


def run_sweep(out, *extra):
    return cli.main(["sweep", *BASE, "--out", str(out), *extra])


def read_csv(path):
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        return r.fieldnames, list(r)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    code = run_sweep(out, "--seeds", "2", "--controller", "hybrid,consensus", "--jobs", "2")
    return code, out


def test_results_csv_has_one_row_per_run_with_parameters_and_summary_metrics(done):
    code, out = done
    assert code == 0
    header, rows = read_csv(out / "results.csv")
    assert header[:len(results.PARAMS)] == list(results.PARAMS)
    for col in ("t_cvg_s", "t_lb_s", "metrics.max_rel_distance_error", "traffic.packets_sent",
                "rtf_achieved", "packets_per_vehicle", "crossings", "converged"):
        assert col in header
    ids = {r["run_id"] for r in rows}
    assert ids == {f"n4-{c}-tolc-s{s}" for c in ("hybrid", "consensus") for s in (1, 2)}
    for r in rows:  # every row is its run's own summary, flattened
        s = json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
        assert int(r["N"]) == len(s["vehicles"]) == 4 and int(r["seed"]) == s["seed"]
        assert r["controller"] == s["controller"] and r["status"] in ("converged",
                                                                     "not_converged")
        assert r["converged"] == str(s["converged"])
        assert float(r["traffic.packets_sent"]) == s["traffic"]["packets_sent"]
        assert float(r["packets_per_vehicle"]) == pytest.approx(
            s["traffic"]["packets_sent"] / 4)
        if s["t_cvg_s"] is not None:
            assert float(r["t_cvg_s"]) == pytest.approx(s["t_cvg_s"])
        assert s["scenario"]["swarm"]["positions"] is None  # rescaled: a random spawn


def test_a_second_invocation_runs_nothing_new(done, capsys):
    _, out = done
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/summary.json")}
    rows_before = read_csv(out / "results.csv")[1]
    capsys.readouterr()
    assert run_sweep(out, "--seeds", "2", "--controller", "hybrid,consensus") == 0
    assert "4 already complete, 0 to run" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/summary.json")} == before
    assert read_csv(out / "results.csv")[1] == rows_before


def test_a_failing_run_is_a_row_not_the_end_and_is_not_retried_unless_asked(tmp_path,
                                                                           monkeypatch):
    real = sweep.Sweep.argv

    def crash_seed_2(self, p):
        if p.seed == 2:
            return [sys.executable, "-c", "import sys; print('boom here', file=sys.stderr); "
                                          "sys.exit(1)"]
        return real(self, p)

    monkeypatch.setattr(sweep.Sweep, "argv", crash_seed_2)
    assert run_sweep(tmp_path, "--seeds", "2") == 1
    rows = {r["run_id"]: r for r in read_csv(tmp_path / "results.csv")[1]}
    bad, good = rows["n4-hybrid-tolc-s2"], rows["n4-hybrid-tolc-s1"]
    assert (bad["status"], bad["exit_code"], bad["error"]) == ("failed", "1", "boom here")
    assert bad["t_cvg_s"] == "" and good["status"] in ("converged", "not_converged")

    def never(self, p):
        raise AssertionError(f"{p.run_id} was started again")

    monkeypatch.setattr(sweep.Sweep, "argv", never)
    assert run_sweep(tmp_path, "--seeds", "2") == 1  # recorded failure, nothing rerun
    monkeypatch.setattr(sweep.Sweep, "argv", real)
    assert run_sweep(tmp_path, "--seeds", "2", "--retry-failed") == 0
    rows = {r["run_id"]: r for r in read_csv(tmp_path / "results.csv")[1]}
    assert rows["n4-hybrid-tolc-s2"]["status"] in ("converged", "not_converged")


def test_an_impossible_spawn_is_a_bad_input_row(tmp_path):
    assert run_sweep(tmp_path, "--seeds", "1", "--set", "camera.range_m=1.0") == 1
    (row,) = read_csv(tmp_path / "results.csv")[1]
    assert row["status"] == "bad_input" and row["exit_code"] == "2"
    assert "Assumption 1" in row["error"]


def test_report_rerenders_a_sweep_directory(done, capsys):
    _, out = done
    for p in (out / "plots").glob("*.png"):
        p.unlink()
    assert cli.main(["report", str(out)]) == 0
    names = {p.name for p in (out / "plots").glob("*.png")}
    assert {"t_cvg.png", "errors.png", "traffic.png", "rtf.png", "child_errors.png"} <= names
    assert "hybrid" in capsys.readouterr().out


def test_bad_grid_is_exit_2(tmp_path):
    assert run_sweep(tmp_path, "--controller", "nope") == 2
    assert run_sweep(tmp_path, "--seeds", "0") == 2
    assert not (tmp_path / "results.csv").exists()


@pytest.mark.parametrize("n", [3, 10, 55, 500])
def test_scaled_scenario_keeps_density_and_fits_the_protocol(n):
    base, _ = scenarios.load("paper-matlab-10")
    s = scaling.scaled(base, n)
    (x0, y0), (x1, y1) = s.swarm.spawn.area
    (bx0, by0), (bx1, by1) = base.swarm.spawn.area
    assert (x1 - x0) * (y1 - y0) / n == pytest.approx((bx1 - bx0) * (by1 - by0) / 10)
    assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx(((bx0 + bx1) / 2, (by0 + by1) / 2))
    ac.check_capacity(s.channel.max_packet_bytes, n)  # raises if the protocol cannot fit
    assert s.channel.max_packet_bytes == 64 or ac.hb_size(n, 1) > 64
    reach = (scaling.layers(n) - 1) * s.pattern.d_e
    (ax0, ay0), (ax1, ay1) = s.world.arena
    assert ax0 <= x0 - reach and ax1 >= x1 + reach and ay0 <= y0 - reach and ay1 >= y1 + reach
    assert s.obstacles == base.obstacles and s.noise == base.noise
    assert scaling.layers(n) * (scaling.layers(n) + 1) // 2 >= n > \
        (scaling.layers(n) - 1) * scaling.layers(n) // 2


def test_explicit_positions_become_a_spawn_of_the_same_density_and_faults_are_trimmed():
    base, _ = scenarios.load("paper-blender-6")
    d = sc.to_dict(base)
    d["faults"] = [{"at_s": 5.0, "kind": "kill", "vehicle": 6},
                   {"at_s": 5.0, "kind": "kill", "vehicle": 2}]
    s = scaling.scaled(sc.from_dict(d), 4)
    assert s.swarm.positions is None and s.swarm.count == 4
    assert [f.vehicle for f in s.faults] == [2]
    xs = [p[0] for p in base.swarm.positions]
    width = max(xs) - min(xs) + 3.0
    (x0, _), (x1, _) = s.swarm.spawn.area
    assert x1 - x0 == pytest.approx(width * math.sqrt(4 / 6))


def test_seed_lists():
    assert grid.parse_seeds("3") == [1, 2, 3]
    assert grid.parse_seeds("5-7") == [5, 6, 7]
    assert grid.parse_seeds("9,2") == [9, 2]
    for bad in ("0", "x", "7-5", ""):
        with pytest.raises(ValueError):
            grid.parse_seeds(bad)


def test_random_obstacles_differ_per_seed_and_stay_in_the_spawn_region():
    base, _ = scenarios.load("paper-matlab-10")
    a = scaling.random_obstacles(base, 5)
    b = scaling.random_obstacles(sc.from_dict({**sc.to_dict(base), "seed": 8}), 5)
    assert len(a.obstacles) == 5 and a.obstacles != b.obstacles
    assert a.obstacles == scaling.random_obstacles(base, 5).obstacles  # seeded
    (x0, y0), (x1, y1) = base.swarm.spawn.area
    for o in a.obstacles:
        assert x0 <= o.circle.center[0] <= x1 and y0 <= o.circle.center[1] <= y1
        assert 0.3 <= o.circle.radius <= 0.4


def _grid_of(scenario, seeds, *sets, count=None):
    import argparse
    args = argparse.Namespace(scenario=scenario, set=list(sets), count=count, seeds=seeds,
                              controller=None, assign=None, obstacles=None)
    return [p.scenario for p in grid.build_grid(args)[1]]


def test_seeds_of_a_generated_scenario_draw_a_new_layout_each():
    a, b = _grid_of("centroid-10", "1,2")
    for s, seed in ((a, 1), (b, 2)):  # each point is the generator expanded with its seed
        assert s.seed == seed and s == scenarios.load("centroid-10", seed=seed)[0]
        assert "generate" not in sc.to_dict(s)  # the input stays a plain scenario
    assert a.swarm.positions != b.swarm.positions
    fixed = _grid_of("centroid-10", "1,2", "generate.spawn.seed=5")  # an explicit seed holds
    assert fixed[0].swarm.positions == fixed[1].swarm.positions
    c, d = _grid_of("centroid-10", "1,2", count="12")  # --count rescales each seed's layout
    assert c.swarm.count == d.swarm.count == 12 and c.swarm.spawn != d.swarm.spawn
    r1, r2 = _grid_of("reef-dense-21", "1,2")  # a reef: new rocks per seed too
    assert r1.obstacles != r2.obstacles and r1.swarm.positions != r2.swarm.positions


def test_seeds_of_a_plain_scenario_keep_its_layout():
    a, b = _grid_of("paper-blender-6", "1,2")
    assert (a.seed, b.seed) == (1, 2) and a.swarm.positions == b.swarm.positions
    assert a.obstacles == b.obstacles
