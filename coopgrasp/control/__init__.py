"""coopgrasp.control."""
