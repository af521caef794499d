"""What factories receive besides their own config: the build-time context of a component."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ComponentContext:
    """What a component factory gets besides its config."""

    robot: str  # robot name ('' for experiment-wide components)
    path: tuple[str | int, ...]  # config path of the component, for located errors
    dt_s: float  # control period
    rng: np.random.Generator  # this component's own named stream: same seed, same run
    approach: np.ndarray | None = None  # the robot's unit approach direction (world)
    kinematics: Any = None  # the robot's Kinematics (None: a point end effector)
    safety: Any = None  # the robot's SafetyConfig
    registries: Any = None  # the plugin registries (a composite component builds its parts)


@dataclass(frozen=True)
class RobotSetup:
    """What a backend needs to know about one robot."""

    name: str  # robot name (topic prefix)
    entry: Any  # the robot's validated RobotEntry config
    path: tuple[str | int, ...]  # config path of the entry, for located errors
    initial_ee_m: np.ndarray | None  # where the end effector should start, if known
    kinematics: Any = None  # robot kinematics (None for a point end effector)


@dataclass(frozen=True)
class BackendSetup:
    """Everything a backend factory receives besides its own config."""

    experiment: Any  # the validated experiment
    robots: list[RobotSetup]  # in loop order
    dt_s: float  # control period
    registries: Any = None  # the plugin registries (hardware drivers are plugins)
    connect: bool = True  # False: validate only, do not open hardware ports
    native: bool = True  # False (--no-native): a backend with a compiled step runs in Python


def component_rng(seed: int, owner: str, part: str) -> np.random.Generator:
    """The named random stream of one component (`owner` a robot or '', `part` e.g. 'sensor'
    or 'events[2]'): the same seed and names give the same stream whatever else the experiment
    holds, so adding a robot or an event changes no other component's noise."""
    import zlib

    key = zlib.crc32(f"{owner}/{part}".encode())
    return np.random.default_rng(np.random.SeedSequence([seed, key]))
