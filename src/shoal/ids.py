"""Typed identifiers.

Vehicle ids are 1-based, as the paper's AUV-1 .. AUV-N; the lowest id anchors the common
frame.  ``Ord`` numbers pyramid slots from the apex (0 = leader), layer by layer, left to
right.
"""

from typing import NewType

VehicleId = NewType("VehicleId", int)
Ord = NewType("Ord", int)

#: destination id of an acoustic broadcast
BROADCAST = VehicleId(0)


def vehicle_ids(count: int) -> list[VehicleId]:
    """The ids of a swarm of ``count`` vehicles: 1 .. count."""
    return [VehicleId(i) for i in range(1, count + 1)]
