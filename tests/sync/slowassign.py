"""A test plugin (docs/plugins.md): the built-in TOLC assigner that takes ``SLOW_S`` wall
seconds over its first call in a process - a vehicle whose plan costs more wall time
than ``run.stall_grace_s`` (a large swarm's route search on a loaded machine).  Imported
by the vehicle processes through PYTHONPATH (tests/sync/test_modes.py)."""

import time

from shoal.assign import BuiltinAssigner

SLOW_S = 4.0
_slept = False


class SlowTolc(BuiltinAssigner):
    def assign(self, starts, slots, keys):
        global _slept
        if not _slept:
            _slept = True
            time.sleep(SLOW_S)  # wall time only: the answer is tolc's
        return super().assign(starts, slots, keys)


def factory(sc=None):
    return SlowTolc("tolc")
