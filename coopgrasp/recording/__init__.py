"""coopgrasp.recording."""
