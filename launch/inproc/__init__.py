"""``shoal run --inproc``: world and vehicles in one process on a virtual clock (deterministic)."""
