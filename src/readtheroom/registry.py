"""A tiny name -> plug-in registry, shared by every pluggable family (pose backends,
VLM backends, prompting strategies, calibrators, policies, gates).

A plug-in declares its name once, in its own module, with the decorator, and registers
its options dataclass (:mod:`readtheroom.options`) with it::

    @VLM_BACKENDS.register("echo", options=EchoOptions)
    class EchoBackend: ...

A family that lives in a package of its own finds its modules itself (``discover``:
every module of the package is imported the first time a name is looked up), and
third-party plug-ins join through an entry-point group (``entry_points``), so adding a
plug-in edits no other file. Heavy optional imports belong inside the plug-in's
methods, so discovering a module costs little.
"""

from __future__ import annotations

import importlib
import logging
import pkgutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from readtheroom.errors import ConfigError
from readtheroom.options import OptionError, OptionSpec, PluginOptions, option_specs

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Plugin:
    """One registered plug-in. ``options`` (if any) is what its factory is called with;
    ``extra`` is the pip extra that installs the modules in ``requires``."""

    name: str
    factory: Callable[..., Any]
    options: type[PluginOptions] | None = None
    extra: str | None = None
    requires: tuple[str, ...] = ()


class Registry(Generic[T]):
    """Maps a name to a plug-in. Looking up an unknown name lists the known ones."""

    def __init__(
        self, family: str, *, discover: str | None = None, entry_points: str | None = None
    ) -> None:
        self.family = family
        self.package = discover
        self.entry_point_group = entry_points
        self._plugins: dict[str, Plugin] = {}
        self._discovered = discover is None and entry_points is None

    def register(
        self,
        name: str,
        *,
        options: type[PluginOptions] | None = None,
        extra: str | None = None,
        requires: tuple[str, ...] = (),
    ) -> Callable[[F], F]:
        """Decorator: ``@REGISTRY.register("name", options=NameOptions)`` on a class or
        factory; with ``options`` it is called with one validated options object."""

        def deco(factory: F) -> F:
            old = self._plugins.get(name)
            if old is not None and _origin(old.factory) != _origin(factory):
                raise ConfigError(
                    f"{self.family} {name!r} is registered twice: by {_origin(old.factory)} "
                    f"and by {_origin(factory)}; rename one"
                )
            self._plugins[name] = Plugin(name, factory, options, extra, requires)
            return factory

        return deco

    def discover(self) -> None:
        """Import the family's package modules and entry points, once."""
        if self._discovered:
            return
        self._discovered = True  # first: a module being imported may look names up
        if self.package is not None:
            package = importlib.import_module(self.package)
            for info in pkgutil.iter_modules(package.__path__):
                if not info.name.startswith("_"):
                    importlib.import_module(f"{self.package}.{info.name}")
        if self.entry_point_group is not None:
            self._load_entry_points(self.entry_point_group)

    def _load_entry_points(self, group: str) -> None:
        from importlib.metadata import entry_points

        for ep in entry_points(group=group):
            try:
                ep.load()  # the module registers its plug-in as it is imported
            except Exception as err:  # a broken third-party plug-in must not stop the rest
                log.warning(
                    "%s plug-in %r (%s) failed to load: %s", self.family, ep.name, ep.value, err
                )
                continue
            if ep.name not in self._plugins:
                log.warning(
                    "entry point %r (%s) registered no %s named %r",
                    ep.name,
                    ep.value,
                    self.family,
                    ep.name,
                )

    def names(self) -> list[str]:
        self.discover()
        return sorted(self._plugins)

    def __iter__(self) -> Iterator[Plugin]:
        return iter(self.plugin(name) for name in self.names())

    def flag_options(self) -> Iterator[tuple[str, OptionSpec]]:
        """``(plug-in name, option)`` for every option of the plug-ins that a flag (or a
        ROS parameter) can give: a scalar one, not marked ``cli=False``."""
        for plugin in self:
            for spec in option_specs(plugin.options) if plugin.options else ():
                if spec.cli and spec.kind:
                    yield plugin.name, spec

    def __contains__(self, name: object) -> bool:
        self.discover()
        return name in self._plugins

    def plugin(self, name: str) -> Plugin:
        self.discover()
        try:
            return self._plugins[name]
        except KeyError:
            known = ", ".join(self.names()) or "none"
            raise ConfigError(f"unknown {self.family} {name!r}; choose one of: {known}") from None

    def factory(self, name: str) -> Callable[..., T]:
        return self.plugin(name).factory

    def options(self, name: str, /, **values: Any) -> PluginOptions | None:
        """The plug-in's validated options from ``values`` (None if it declares none)."""
        plugin = self.plugin(name)
        if plugin.options is None:
            return None
        known = [s.name for s in option_specs(plugin.options)]
        unknown = [key for key in values if key not in known]
        if unknown:
            raise ConfigError(
                f"{self.family} {name!r}: bad option: unexpected {', '.join(map(repr, unknown))}; "
                f"its options are: {', '.join(known) or 'none'}"
            )
        try:
            return plugin.options(**values)
        except OptionError as err:
            raise ConfigError(f"{self.family} {name!r}: option {err}") from None

    def create(self, name: str, /, **values: Any) -> T:
        """Build ``name``: its options from ``values``, then the plug-in from them."""
        plugin = self.plugin(name)
        options = self.options(name, **values)
        if options is None:
            return plugin.factory(**values)  # type: ignore[no-any-return]
        return plugin.factory(options)  # type: ignore[no-any-return]


def _origin(factory: Callable[..., Any]) -> str:
    return f"{getattr(factory, '__module__', '?')}.{getattr(factory, '__qualname__', factory)}"
