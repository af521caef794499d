"""coopgrasp.robots."""
