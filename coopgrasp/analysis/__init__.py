"""coopgrasp.analysis."""
