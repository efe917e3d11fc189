"""Seeded random streams, one per subsystem.

Every consumer of randomness asks for its own named stream derived from the scenario seed,
so adding draws in one subsystem never changes another's sequence:

    rng = stream(seed, "channel")
    rng = stream(seed, "camera", vehicle_id)
"""

import zlib

import numpy as np


def stream(seed: int, name: str, *extra: int) -> np.random.Generator:
    """A generator for subsystem ``name`` (and optional integer qualifiers) of ``seed``."""
    key = [int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode()), *(int(x) & 0xFFFFFFFF for x in extra)]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(key)))
