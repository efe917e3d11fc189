"""``shoal fuzz``: 20 000 random and mutated payloads on every key the five vehicles may
write, during a real run (the bench sends 100 000).  Nothing crashes, every bad message is
counted where it lands with the reason the fuzzer predicted, junk acoustic payloads relayed
by the world are counted by their receivers, and the formation still completes."""

import json
import subprocess

import pytest

from .conftest import SHOAL, N, assert_safe_and_accounted, write_small

pytestmark = pytest.mark.system


def test_fuzzing_every_vehicle_key_is_counted_and_harmless(tmp_path):
    out = tmp_path / "fuzz"
    r = subprocess.run([*SHOAL, "fuzz", str(write_small(tmp_path, 2)), "--out", str(out),
                        "--messages", "20000", "--rtf", "10", "--fuzz-seed", "7",
                        "--progress", "never"], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    f = json.loads((out / "fuzz.json").read_text())
    assert f["ok"] and all(f["checks"].values()), f["checks"]
    assert f["sent"] == 20000 and f["relayed_tx"] > 0
    exp = f["expected"]
    for kind in ("cmd", "tx", "status"):  # every kind of bad input was exercised
        for reason in ("malformed", "invalid", "spoofed", "oversize"):
            assert exp[kind].get(reason, 0) > 0, (kind, reason, exp)
    assert sum(sum(v.values()) for v in exp.values()) + f["relayed_tx"] == f["sent"]
    for kind in ("cmd", "tx"):  # the world counted exactly what was predicted
        for reason, n in exp[kind].items():
            assert f["world_drops"][kind][reason] == n
    assert sum(f["rx_junk_delivered"].values()) > 0
    assert f["rx_junk_delivered"] == f["rx_drop_counted"]
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] and s["members"] == list(range(1, N + 1))
    assert all(p["exit_code"] == 0 for p in s["processes"])
    assert_safe_and_accounted(s)
    # rejected Tx are packets too: dropped with the decoder's reason in the channel's books
    tr = s["traffic"]["packets_dropped"]
    for reason, n in exp["tx"].items():
        assert tr.get(reason, 0) >= n
