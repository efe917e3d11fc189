"""The vehicle: a sans-IO state machine (``Vehicle.handle(event, now) -> list[action]``)."""
