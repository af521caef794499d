"""coopgrasp.sensors."""
