"""The default registries: coopgrasp's own components (registered by `default_registries`, never
at import) and the entry-point plugins.

Factories are given as "module:attr" strings so that heavy modules (pybullet, Pinocchio) are
imported only when an experiment uses them.
"""

from __future__ import annotations

from coopgrasp.config import components as c
from coopgrasp.config.schema import SumTrajectoryConfig
from coopgrasp.registry import Registries, load_entry_point_plugins


def register_builtins(registries: Registries) -> None:
    """Register every built-in component type."""
    registries.backend.register(
        c.PybulletBackendConfig, "coopgrasp.backends.pybullet:PybulletBackend"
    )
    registries.backend.register(c.MujocoBackendConfig, "coopgrasp.backends.mujoco:MujocoBackend")
    registries.backend.register(c.IdealBackendConfig, "coopgrasp.backends.ideal:IdealBackend")
    registries.backend.register(
        c.HardwareBackendConfig, "coopgrasp.backends.hardware.backend:HardwareBackend"
    )
    registries.driver.register(
        c.SerialDriverConfig, "coopgrasp.backends.hardware.serial_driver:SerialDriver"
    )
    registries.sensor.register(c.IdealSensorConfig, "coopgrasp.sensors.ideal:IdealSensor")
    registries.sensor.register(
        c.FlexiforceA201Config, "coopgrasp.sensors.flexiforce:FlexiforceA201"
    )
    registries.controller.register(
        c.OptimalAdmittanceConfig, "coopgrasp.control.admittance:OptimalAdmittance"
    )
    registries.motion.register(
        c.EePositionMotionConfig, "coopgrasp.control.motion:EePositionMotion"
    )
    registries.motion.register(c.JointPidConfig, "coopgrasp.control.pid:JointPidMotion")
    registries.motion.register(c.KinematicMotionConfig, "coopgrasp.control.motion:KinematicMotion")
    registries.trajectory.register(c.WaypointsConfig, "coopgrasp.control.trajectory:Waypoints")
    registries.trajectory.register(c.SinusoidConfig, "coopgrasp.control.trajectory:Sinusoid")
    registries.trajectory.register(
        SumTrajectoryConfig, "coopgrasp.control.trajectory:SumTrajectory"
    )
    registries.event.register(c.PushObjectConfig, "coopgrasp.pipeline.events:PushObject")
    registries.event.register(c.WithdrawSupportConfig, "coopgrasp.pipeline.events:WithdrawSupport")
    registries.event.register(
        c.SetObjectStiffnessConfig, "coopgrasp.pipeline.events:SetObjectStiffness"
    )
    registries.event.register(c.SensorFaultConfig, "coopgrasp.pipeline.events:SensorFault")
    registries.event.register(c.ContactLossConfig, "coopgrasp.pipeline.events:ContactLoss")
    registries.event.register(c.TargetOffsetConfig, "coopgrasp.pipeline.events:TargetOffset")
    registries.event.register(
        c.SetObjectFrictionConfig, "coopgrasp.pipeline.events:SetObjectFriction"
    )


def default_registries(*, plugins: bool = True) -> Registries:
    """A fresh set of registries with the built-in components (and entry-point plugins)."""
    registries = Registries()
    register_builtins(registries)
    if plugins:
        load_entry_point_plugins(registries)
    return registries
