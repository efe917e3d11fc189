"""``shoal plan``: JSON == CSV, output consistent with the core, every bad input -> exit 2."""

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shoal.assign import METHODS, plan
from shoal.launch.cli import main as cli_main
from shoal.pattern import make_pattern

EXAMPLES = Path(__file__).resolve().parents[2] / "scenarios" / "examples"


def run(capsys, *argv):
    """(exit code, stdout, stderr) of an in-process ``shoal`` call."""
    try:
        code = cli_main([str(a) for a in argv])
    except SystemExit as e:            # argparse's own errors (a non-numeric --d-e ...)
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def write_both(tmp_path, ids, xy):
    rows = [{"id": int(i), "x": float(x), "y": float(y)} for i, (x, y) in zip(ids, xy, strict=True)]
    j = tmp_path / "p.json"
    j.write_text(json.dumps(rows))
    c = tmp_path / "p.csv"
    c.write_text("id,x,y\n" + "".join(f"{r['id']},{r['x']!r},{r['y']!r}\n" for r in rows))
    return j, c


@pytest.mark.parametrize("method", METHODS)
def test_json_and_csv_give_the_same_output_consistent_with_the_core(capsys, tmp_path, method):
    rng = np.random.default_rng(5)
    ids = rng.choice(100, 17, replace=False) + 1
    xy = rng.uniform(-20, 20, (17, 2))
    j, c = write_both(tmp_path, ids, xy)
    code_j, out_j, err_j = run(capsys, "plan", j, "--assign", method, "--d-e", 2.0, "--phi-e", 40)
    code_c, out_c, _ = run(capsys, "plan", c, "--assign", method, "--d-e", 2.0, "--phi-e", 40)
    assert code_j == code_c == 0 and err_j == ""
    assert out_j == out_c
    doc = json.loads(out_j)
    core = plan([int(i) for i in ids], xy, make_pattern("pyramid", 2.0, 40.0), method)
    assert [s["ord"] for s in doc["slots"]] == list(range(17))
    assert [s["parent"] for s in doc["slots"]] == list(core.parent)
    assert np.allclose([[s["x"], s["y"]] for s in doc["slots"]], core.slots)
    assert [a["id"] for a in doc["assignment"]] == [int(i) for i in ids]     # input order
    for a, start in zip(doc["assignment"], xy, strict=True):
        assert a["ord"] == core.ord_of[a["id"]]
        slot = doc["slots"][a["ord"]]
        eta = math.radians(a["eta_deg"])
        end = start + a["d"] * np.array([math.cos(eta), math.sin(eta)])
        assert np.allclose(end, [slot["x"], slot["y"]])
    assert doc["crossings"] == core.crossings
    assert math.isclose(doc["total"], sum(a["d"] for a in doc["assignment"]))
    assert math.isclose(doc["longest"], max(a["d"] for a in doc["assignment"]))


def test_shipped_examples_agree(capsys):
    code_j, out_j, _ = run(capsys, "plan", EXAMPLES / "positions-10.json")
    code_c, out_c, _ = run(capsys, "plan", EXAMPLES / "positions-10.csv")
    assert code_j == code_c == 0 and out_j == out_c
    doc = json.loads(out_j)
    assert len(doc["assignment"]) == 10 and doc["method"] == "tolc"
    assert doc["pattern"] == {**doc["pattern"], "kind": "pyramid", "d_e": 3.5, "phi_e_deg": 30.0}


def test_csv_with_extra_columns_reordered_and_blank_lines(capsys, tmp_path):
    j, _ = write_both(tmp_path, [3, 1, 2], [[0, 0], [5, 1], [2, 4]])
    c = tmp_path / "odd.csv"
    c.write_text("y, heading ,ID,x\n\n0,90,3,0\n1,0,1,5\n\n4,0,2,2\n")
    assert run(capsys, "plan", c)[1] == run(capsys, "plan", j)[1]


BAD_FILES = [  # (file name, content, words that must appear in the message)
    ("e.json", "[]", ["no vehicles"]),
    ("h.csv", "id,x,y\n", ["no vehicles"]),
    ("empty.csv", "", ["empty CSV"]),
    ("bad.json", "[{\"id\": 1, \"x\": 0, \"y\": 0},", ["invalid JSON"]),
    ("obj.json", "{\"id\": 1, \"x\": 0, \"y\": 0}", ["must be a list"]),
    ("key.json", "[{\"id\": 1, \"x\": 0}]", ["entry 0", "missing key 'y'"]),
    ("col.csv", "id,y\n1,2\n", ["lacks column 'x'"]),
    ("short.csv", "id,x,y\n1,2\n", ["line 2", "2 fields"]),
    ("nan.csv", "id,x,y\n1,0,0\n2,nan,1\n", ["id 2", "x is not finite"]),
    ("nan.json", "[{\"id\": 4, \"x\": 1, \"y\": NaN}]", ["id 4", "y is not finite"]),
    ("inf.csv", "id,x,y\n1,inf,0\n", ["x is not finite"]),
    ("word.csv", "id,x,y\n1,east,0\n", ["x must be a number", "east"]),
    ("str.json", "[{\"id\": 1, \"x\": [1], \"y\": 0}]", ["x must be a number"]),
    ("dup.csv", "id,x,y\n1,0,0\n2,1,1\n1,2,2\n", ["duplicate id 1"]),
    ("dup.json", "[{\"id\": 7, \"x\": 0, \"y\": 0}, {\"id\": 7, \"x\": 1, \"y\": 0}]",
     ["duplicate id 7"]),
    ("zero.csv", "id,x,y\n0,0,0\n", ["id must be"]),
    ("frac.json", "[{\"id\": 1.5, \"x\": 0, \"y\": 0}]", ["id must be"]),
    ("abc.csv", "id,x,y\nabc,0,0\n", ["id must be", "abc"]),
    ("bool.json", "[{\"id\": true, \"x\": 0, \"y\": 0}]", ["id must be"]),
]


@pytest.mark.parametrize("name,content,words", BAD_FILES)
def test_bad_files_exit_2_naming_the_problem(capsys, tmp_path, name, content, words):
    path = tmp_path / name
    path.write_text(content)
    code, out, err = run(capsys, "plan", path)
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    for w in words:
        assert w in err


def test_unreadable_inputs_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "plan", tmp_path / "nowhere.json")
    assert code == 2 and "cannot read" in err and "nowhere.json" in err
    code, _, err = run(capsys, "plan", tmp_path)
    assert code == 2 and "cannot read" in err
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00id,x,y")
    code, _, err = run(capsys, "plan", binary)
    assert code == 2 and "cannot read" in err


@pytest.mark.parametrize("args,words", [
    (["--d-e", "0"], ["--d-e", "positive"]),
    (["--d-e", "-3"], ["--d-e"]),
    (["--d-e", "nan"], ["--d-e"]),
    (["--phi-e", "0"], ["--phi-e", "(0, 90)"]),
    (["--phi-e", "90"], ["--phi-e"]),
    (["--phi-e", "135"], ["--phi-e"]),
    (["--assign", "greedy"], ["unknown method 'greedy'", "tolc-uncross"]),
    (["--pattern", "circle"], ["unknown pattern kind 'circle'"]),
    (["--d-e", "far"], ["--d-e", "far"]),
])
def test_bad_parameters_exit_2_naming_the_problem(capsys, args, words):
    code, out, err = run(capsys, "plan", EXAMPLES / "positions-10.json", *args)
    assert code == 2 and out == ""
    for w in words:
        assert w in err


def test_real_subprocess_run(tmp_path):
    cmd = [sys.executable, "-m", "shoal.launch.cli", "plan"]
    ok = subprocess.run([*cmd, str(EXAMPLES / "positions-10.csv"), "--assign", "tolc-uncross"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert doc["crossings"] == 0 and sorted(a["ord"] for a in doc["assignment"]) == list(range(10))
    bad = tmp_path / "bad.csv"
    bad.write_text("id,x,y\n1,0,0\n1,1,1\n")
    fail = subprocess.run([*cmd, str(bad)], capture_output=True, text=True, timeout=60)
    assert fail.returncode == 2 and "duplicate id 1" in fail.stderr and fail.stdout == ""


def test_dash_reads_standard_input(capsys, monkeypatch):

    text = (EXAMPLES / "positions-10.csv").read_text()
    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    code, out, _ = run(capsys, "plan", "-")
    assert code == 0 and out == run(capsys, "plan", EXAMPLES / "positions-10.csv")[1]


@pytest.mark.parametrize("seed", range(4))
def test_the_fast_json_path_reads_what_the_checking_path_reads(seed):
    """plan._fast_json (one msgspec pass) and the per-entry checks agree on valid input
    (ints and floats mixed, extra keys, any id order); on anything else it steps aside."""
    from shoal.launch import plan as plan_cmd

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    ids = rng.permutation(np.arange(1, 10 * n + 1))[:n]
    xy = rng.normal(0, 50, (n, 2))
    doc = [{"id": int(v), "x": float(x) if k % 3 else int(x), "y": float(y), "note": k}
           for k, (v, (x, y)) in enumerate(zip(ids, xy, strict=True))]
    text = json.dumps(doc)
    fast = plan_cmd._fast_json(text)
    rows = plan_cmd._rows_from_json(text)
    assert fast is not None
    assert fast[0] == [int(r[0]) for r in rows] == [int(v) for v in ids]
    assert np.array_equal(fast[1], np.array([(float(r[1]), float(r[2])) for r in rows]))
    for bad in ('[{"id": 1, "x": "2", "y": 0}]', '[{"id": 0, "x": 1, "y": 0}]',
                '[{"id": 1, "x": 1, "y": 0}, {"id": 1, "x": 2, "y": 0}]', "[]"):
        assert plan_cmd._fast_json(bad) is None
