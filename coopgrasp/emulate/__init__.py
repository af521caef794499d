"""`coopgrasp emulate`: robot boards on ptys speaking the serial protocol, a simulator behind
them (an application above the pipeline, not a backend): faults.py (what can go wrong),
device.py (one board and its wire), server.py (the boards and the physics, served in time)."""
