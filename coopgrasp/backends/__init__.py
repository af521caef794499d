"""coopgrasp.backends."""
