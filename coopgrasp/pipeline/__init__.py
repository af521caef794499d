"""coopgrasp.pipeline."""
