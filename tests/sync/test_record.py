"""The record is lossless: at 31 vehicles, run.mcap holds every Rx the world published.

The world never runs more than a window ahead of the recorder (docs/sync.md), so the
record cannot fall behind by more than its queue holds; before this, 31 vehicles lost
8-13 % of the receptions.  A real ``shoal run`` of the sharing phase (40 s of sim time)."""

import json
import subprocess
import sys
from collections import Counter

import pytest

from shoal import exitcodes, wire
from shoal.launch.analysis import recorder

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


@pytest.mark.system
def test_at_31_vehicles_the_record_holds_every_rx_the_world_published(tmp_path):
    out = tmp_path / "r31"
    r = subprocess.run([*SHOAL, "run", "swarm-55", "--set", "swarm.count=31", "--set",
                        "run.max_sim_s=40", "--set", "swarm.spawn.area=[[-14.0, -14.0], [14.0, 14.0]]",
                        "--rtf", "max", "--out", str(out), "--progress",
                        "never"], capture_output=True, text=True, timeout=600)
    assert r.returncode == exitcodes.NOT_CONVERGED, r.stderr[-3000:]  # not complete at 40 s: the sharing phase
    world = json.loads((out / "world.json").read_text())
    published = world["traffic"]["packets_delivered"] + world["traffic"]["duplicates"]
    kinds = Counter(type(m).__name__ for _, m, _, _ in recorder.read(out / "run.mcap")
                    if isinstance(m, wire.Rx | wire.Sense))
    assert published > 5_000  # (13 103 at seed 55)
    assert kinds["Rx"] == published
    assert "misses" not in r.stderr
