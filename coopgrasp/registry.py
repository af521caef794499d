"""Plugin registries: one per component kind, factories registered against config classes.

Nothing registers at import time, and this module knows no component: `coopgrasp.builtins`
assembles the default set (`default_registries()`: the built-in components and, optionally,
every third-party plugin found under the `coopgrasp.plugins` entry-point group). A plugin entry
point names a callable `register(registries) -> None`.
"""

from __future__ import annotations

import importlib
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any

from pydantic import BaseModel

from coopgrasp.core import protocols
from coopgrasp.core.errors import BuildError
from coopgrasp.core.protocols import missing_members

ENTRY_POINT_GROUP = "coopgrasp.plugins"

#: The component kinds, in the order `coopgrasp plugins` prints them.
KINDS: tuple[str, ...] = (
    "backend",
    "sensor",
    "controller",
    "motion",
    "trajectory",
    "event",
    "driver",
)


class RegistryError(Exception):
    """A component was registered twice, or a factory cannot be found or loaded."""


class PluginError(Exception):
    """A third-party plugin failed to load; the message names the entry point."""


def type_tag(config_cls: type[BaseModel]) -> str:
    """The `type:` discriminator value of a component config class (its `type` Literal)."""
    fld = config_cls.model_fields.get("type")
    if fld is None:
        raise RegistryError(f"{config_cls.__name__} has no 'type' field")
    args = typing.get_args(fld.annotation)
    if typing.get_origin(fld.annotation) is not typing.Literal or len(args) != 1:
        raise RegistryError(f"{config_cls.__name__}.type must be a Literal of one string")
    return str(args[0])


@dataclass(frozen=True)
class Entry:
    """One registered component type."""

    kind: str  # component kind, e.g. "controller"
    tag: str  # the YAML `type:` value
    config_cls: type[BaseModel]  # the pydantic model of its YAML block
    factory: Callable[..., Any] | str  # callable, or "module:attr" resolved on first use
    origin: str  # "coopgrasp" or the plugin's entry-point name

    def resolve(self) -> Callable[..., Any]:
        """The factory callable, importing it lazily when given as "module:attr"."""
        if callable(self.factory):
            return self.factory
        module_name, _, attr = self.factory.partition(":")
        try:
            factory: Callable[..., Any] = getattr(  # getattr-ok: a factory
                importlib.import_module(module_name), attr
            )
            return factory
        except (ImportError, AttributeError) as exc:
            raise RegistryError(
                f"{self.kind} type '{self.tag}': cannot load factory {self.factory!r}: {exc}"
            ) from exc

    @property
    def summary(self) -> str:
        """First line of the config class docstring."""
        return (
            (self.config_cls.__doc__ or "").strip().splitlines()[0]
            if self.config_cls.__doc__
            else ""
        )


@dataclass
class Registry:
    """The registered types of one component kind, checked against the kind's Protocol."""

    kind: str
    protocol: type | None = None  # what every product must satisfy (coopgrasp.core.protocols)
    _entries: dict[str, Entry] = field(default_factory=dict)
    _by_cls: dict[type, Entry] = field(default_factory=dict)

    def register(
        self,
        config_cls: type[BaseModel],
        factory: Callable[..., Any] | str,
        *,
        origin: str = "coopgrasp",
    ) -> None:
        """Register `factory(config, ...)` as the builder for configs of `config_cls`."""
        tag = type_tag(config_cls)
        if tag in self._entries:
            other = self._entries[tag]
            raise RegistryError(
                f"{self.kind} type '{tag}' from {origin} is already registered by {other.origin}"
            )
        entry = Entry(self.kind, tag, config_cls, factory, origin)
        self._entries[tag] = entry
        self._by_cls[config_cls] = entry

    def __iter__(self) -> Iterator[Entry]:
        return iter(self._entries.values())

    def __len__(self) -> int:
        return len(self._entries)

    def tags(self) -> list[str]:
        """The registered `type:` values."""
        return list(self._entries)

    def config_classes(self) -> tuple[type[BaseModel], ...]:
        """The config classes, in registration order (for building the YAML unions)."""
        return tuple(e.config_cls for e in self._entries.values())

    def create(
        self, config: BaseModel, *args: Any, at: tuple[str | int, ...] = (), **kwargs: Any
    ) -> Any:
        """Build the component for `config` with its registered factory, and check it against
        the kind's Protocol: a product lacking a member is a BuildError located at the
        component's `type:` (`at` is the component's config path)."""
        # a config class narrowed by the experiment model (e.g. `sum` with the leaf union) is
        # found through its registered base
        entry = next((self._by_cls[c] for c in type(config).__mro__ if c in self._by_cls), None)
        if entry is None:
            raise RegistryError(f"no {self.kind} factory registered for {type(config).__name__}")
        product = entry.resolve()(config, *args, **kwargs)
        if self.protocol is not None:
            missing = missing_members(product, self.protocol)
            if missing:
                origin = "" if entry.origin == "coopgrasp" else f" of plugin '{entry.origin}'"
                raise BuildError(
                    (*at, "type"),
                    f"{self.kind} type '{entry.tag}'{origin} builds a "
                    f"{type(product).__name__} that lacks {', '.join(missing)} "
                    f"(the {self.protocol.__name__} protocol, coopgrasp.core.protocols)",
                )
        return product


@dataclass
class Registries:
    """One Registry per component kind. Create with `default_registries()` or `Registries()`."""

    backend: Registry = field(default_factory=lambda: Registry("backend", protocols.Backend))
    sensor: Registry = field(default_factory=lambda: Registry("sensor", protocols.Sensor))
    controller: Registry = field(
        default_factory=lambda: Registry("controller", protocols.Controller)
    )
    motion: Registry = field(default_factory=lambda: Registry("motion", protocols.Motion))
    trajectory: Registry = field(
        default_factory=lambda: Registry("trajectory", protocols.Trajectory)
    )
    event: Registry = field(default_factory=lambda: Registry("event", protocols.Event))
    driver: Registry = field(default_factory=lambda: Registry("driver", protocols.Driver))
    plugins: list[str] = field(default_factory=list)  # names of loaded plugin entry points

    def kind(self, name: str) -> Registry:
        """The registry of one kind by name."""
        if name not in KINDS:
            raise RegistryError(f"unknown component kind {name!r}; kinds: {', '.join(KINDS)}")
        registry: Registry = getattr(self, name)  # getattr-ok: one of its own fields
        return registry

    def all(self) -> Iterator[Registry]:
        """Every registry, in KINDS order."""
        return (getattr(self, k) for k in KINDS)  # getattr-ok: its own fields


def load_entry_point_plugins(registries: Registries) -> None:
    """Call every `coopgrasp.plugins` entry point with `registries`; fail loudly on any error."""
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            register = ep.load()
            register(registries)
        except Exception as exc:  # a broken plugin must name itself, whatever it raised
            raise PluginError(
                f"plugin '{ep.name}' ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
            ) from exc
        registries.plugins.append(ep.name)
