"""shoal.agents: the vehicle process, a thin Zenoh adapter around shoal.vehicle."""
