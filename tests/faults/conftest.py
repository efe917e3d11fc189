"""Shared helpers of the fault tests: a small open-water swarm that builds fast.

Five vehicles in a 10 m square (every one sees the others), heartbeats every 3 s and loss
declared after 12 s of silence, rtf 50: a clean run completes in ~45 s of sim time (~1 s of
wall time in-process, ~5 s with processes).  ``tolc-uncross``: legs that cross are swapped
(with crossing legs, rebuilt formations collide more; docs/reliability.md).  The per-link
channel (``collisions = "none"``): a 12 s ``lost_after_s`` is shorter than the heartbeat
spacing a 5-vehicle TDMA frame allows on one shared medium (docs/channel.md).
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from shoal import scenario as sc

SHOAL = (sys.executable, "-m", "shoal.launch.cli")
N = 5
SMALL = """
name = "faults-5"
seed = {seed}
[swarm]
count = 5
spawn = {{ area = [[-5.0, -5.0], [5.0, 5.0]], min_separation = 2.0 }}
[strategy]
assignment = "tolc-uncross"
heartbeat_s = 3.0
lost_after_s = 12.0
[run]
rtf = 50.0
max_sim_s = 700.0
[channel]
collisions = "none"
"""


def small(seed: int, faults=(), sets=()) -> sc.Scenario:
    from shoal.launch.inputs import faults as fl

    return fl.with_cli_faults(sc.loads(SMALL.format(seed=seed), list(sets)), list(faults))


def write_small(tmp_path: Path, seed: int) -> Path:
    p = tmp_path / f"faults-5-{seed}.toml"
    p.write_text(SMALL.format(seed=seed))
    return p


#: real-time factor of the multi-process tests: at 25, lost_after_s (12 s) is 0.48 s of wall
#: time, enough for a shared, loaded CI machine (at 50 overload caused spurious epochs)
PROC_RTF = "25"


def shoal_run(tmp_path: Path, seed: int, *extra: str, timeout: float = 240.0):
    """``shoal run`` of the small scenario as a real multi-process run; (rc, summary, out)."""
    out = tmp_path / f"run-{seed}"
    r = subprocess.run([*SHOAL, "run", str(write_small(tmp_path, seed)), "--out", str(out),
                        "--progress", "never", "--rtf", PROC_RTF, *extra],
                       capture_output=True, text=True, timeout=timeout)
    summary = json.loads((out / "summary.json").read_text()) \
        if (out / "summary.json").exists() else None
    return r, summary, out


def assert_safe_and_accounted(s: dict) -> None:
    """Safety (one set and distinct slots per epoch) and exact accounting of any run."""
    saf = s["safety"]
    assert saf["plan_violations"] == [], saf["plan_violations"]
    assert saf["slot_violations"] == [], saf["slot_violations"]
    assert saf["epochs_planned"] >= 1
    acc = s["accounting"]
    why = (f"lost={acc['lost']} unaccounted={acc['unaccounted']} rx_unique={acc['rx_unique']} "
           f"delivered={acc['packets_delivered']} copies={acc['rx_copies']}/"
           f"{acc['duplicates']} gap={acc.get('record_gap_s')} "
           f"tail={(s.get('recorder') or {}).get('tail')}")
    assert acc["unaccounted"] == 0 and acc["lost"] == 0, why
    assert acc["unexpected"] == 0 and acc["vehicle_excess"] == {}, acc
    assert acc["packets_sent"] == acc["packets_delivered"] + sum(acc["packets_dropped"].values())
    assert acc["rx_unique"] == acc["packets_delivered"] and acc["rx_copies"] == acc["duplicates"]


def final_plan(s: dict) -> dict[int, int]:
    """vehicle id -> ord of the final epoch's plan (from summary.json)."""
    return {v["id"]: v["ord"] for v in s["vehicles"] if v["ord"] is not None
            and v["epoch"] == s["epoch"]}


@pytest.fixture
def run_small(tmp_path):
    return lambda seed, *extra, **kw: shoal_run(tmp_path, seed, *extra, **kw)
