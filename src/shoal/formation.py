"""When a formation is complete, from the vehicles' own reports (pure; docs/run.md).

    every live vehicle's latest Status has phase "arrived" in the same epoch, and the
    vehicles arrived in that epoch are exactly that epoch's members.

The launcher's run state (``shoal.launch.analysis.state``), the world process (which stops the run
itself, docs/sync.md) and the in-process runner all decide with this one function.
"""

from collections.abc import Mapping

from . import wire

ARRIVED = "arrived"


def complete(latest: Mapping[int, wire.Status | None], live) -> bool:
    """``latest``: each vehicle's latest Status (None: it has not reported since it last
    (re)started); ``live``: the vehicles whose process is up."""
    live = set(live)
    if not live:
        return False
    statuses = [latest.get(v) for v in live]
    if any(s is None or s.phase != ARRIVED for s in statuses):
        return False
    if len({s.epoch for s in statuses}) != 1:
        return False
    members = {int(m) for m in statuses[0].members}
    return bool(members) and members == live
