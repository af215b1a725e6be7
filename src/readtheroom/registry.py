"""A tiny name -> factory registry, shared by every pluggable family (pose backends,
VLM backends, prompting strategies, policies, gates).

Backends register lazily by import path so that heavy optional imports happen only
when the backend is actually chosen.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Generic, TypeVar

from readtheroom.errors import ConfigError

T = TypeVar("T")


class Registry(Generic[T]):
    """Maps a name to a factory. ``get`` of an unknown name lists the known ones."""

    def __init__(self, family: str) -> None:
        self.family = family
        self._factories: dict[str, Callable[..., T]] = {}
        self._lazy: dict[str, str] = {}

    def register(self, name: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
        """Decorator: ``@REGISTRY.register("name")`` on a class or factory function."""

        def deco(factory: Callable[..., T]) -> Callable[..., T]:
            self._factories[name] = factory
            return factory

        return deco

    def register_lazy(self, name: str, target: str) -> None:
        """Register ``"package.module:attr"``, imported the first time ``name`` is used."""
        self._lazy[name] = target

    def names(self) -> list[str]:
        return sorted(set(self._factories) | set(self._lazy))

    def factory(self, name: str) -> Callable[..., T]:
        if name not in self._factories and name in self._lazy:
            module_name, _, attr = self._lazy[name].partition(":")
            module = importlib.import_module(module_name)
            self._factories[name] = getattr(module, attr)
        try:
            return self._factories[name]
        except KeyError:
            known = ", ".join(self.names()) or "none"
            raise ConfigError(f"unknown {self.family} {name!r}; choose one of: {known}") from None

    def create(self, name: str, /, **kwargs: object) -> T:
        return self.factory(name)(**kwargs)

    def __contains__(self, name: object) -> bool:
        return name in self._factories or name in self._lazy
