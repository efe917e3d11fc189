"""One run of the paper's Fig. 7 protocol, in-process, for the tests that need a real one."""

import json
from argparse import Namespace
from pathlib import Path


def summary(seed: int, out: Path, sets=()) -> dict:
    """paper-matlab-10 with four random rocks, as ``shoal sweep --obstacles 4`` builds it
    (``sets``: ``--set`` overrides): its summary.json."""
    from shoal.launch.experiments import scaling
    from shoal.launch.inproc import command as inproc_cmd
    from shoal.launch.inputs import scenarios

    s, _ = scenarios.load("paper-matlab-10", list(sets), seed)
    s = scaling.random_obstacles(s, 4)
    code = inproc_cmd.execute(Namespace(progress="never", no_record=True), s, out, "fig7")
    assert code == 0
    return {**json.loads((out / "summary.json").read_text()), "_scenario": s}
