"""shoal: the pure core of the swarm runtime.

Nothing in this package imports zenoh or pymunk, reads a clock or uses a global RNG:
time is passed in, randomness comes from :mod:`shoal.rng` streams derived from the
scenario seed.  The world (``shoal.world``), the vehicle process (``shoal.agents``) and
the launcher (``shoal.launch``) are adapters around it.
"""

__version__ = "0.1.0"
