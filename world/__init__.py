"""shoal.world: physics (pymunk), sensors, the acoustic channel, the world loop and its Zenoh adapter."""
