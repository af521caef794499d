"""coopgrasp: declarative experiments for cooperative robot grasping with force control."""

__version__ = "0.1.0"
