"""Hardware backends: per-robot drivers behind the same Backend protocol as the simulators."""
