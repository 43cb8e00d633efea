"""The one plug-in mechanism: a :class:`Registry` of named members per kind (detectors, mask sources, feature
methods, matchers, benchmarks), open to other packages through the entry-point group ``semavoid.<kind>s``.

Built-in members register where they are defined (``@DETECTORS.register("disk")``, or the kind's own alias such as
``register_detector``); a kind whose members are costly to import (benchmarks, matchers) names their modules as
``builtins``, imported the first time the registry is read, so that importing the kind does not load them (training
loads no benchmark). A third-party package names, in its ``pyproject.toml``, the module that registers its members
(or the member itself), and that group is imported the first time a name is not found. A plug-in that fails to
import is logged, never fatal: the other members still work.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping
from importlib import import_module
from importlib.metadata import entry_points
from types import ModuleType
from typing import Any, Generic, TypeVar

from .errors import ConfigError
from .utils import check_kwargs

__all__ = ["Registry"]

log = logging.getLogger("semavoid")

T = TypeVar("T")
M = TypeVar("M")


def _origin(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', type(obj).__qualname__)}"


class Registry(Mapping[str, T], Generic[T]):
    """Name -> member of one kind (a class, or a record such as a benchmark), read like a ``dict``.

    Args:
        kind: what a member is, in messages (``"detector"``, ``"feature method"``).
        base: the class every member must subclass (None: no check, e.g. records).
        group: the entry-point group (default ``semavoid.<kind>s``, spaces as underscores).
        origin: what a member is defined by, to tell a re-registration of the same definition (a reloaded module:
            replaced) from another one under a taken name (an error); default the member itself.
        builtins: modules that register built-in members, imported on the first read (lookup, listing, ``[]``).
    """

    def __init__(
        self,
        kind: str,
        base: type | None = None,
        *,
        group: str | None = None,
        origin: Callable[[T], Any] | None = None,
        builtins: tuple[str, ...] = (),
    ):
        self.kind, self.base = kind, base
        self.group = group or f"semavoid.{kind.replace(' ', '_')}s"
        self._origin = origin or (lambda member: member)
        self._members: dict[str, T] = {}
        self._plugins: list[str] | None = None
        self._builtins = builtins

    def _load_builtins(self) -> None:
        # each taken off before it is imported: one that reads the registry while it loads is not imported again
        while self._builtins:
            module, self._builtins = self._builtins[0], self._builtins[1:]
            import_module(module)

    def __getitem__(self, name: str) -> T:
        self._load_builtins()
        return self._members[name]

    def __iter__(self) -> Iterator[str]:
        self._load_builtins()
        return iter(self._members)

    def __len__(self) -> int:
        self._load_builtins()
        return len(self._members)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(sorted(self))})"

    def check_member(self, member: Any, what: str) -> None:
        """Raise ConfigError unless ``member`` is a subclass of :attr:`base` (``what`` names it in the message)."""
        if self.base is not None and not (isinstance(member, type) and issubclass(member, self.base)):
            raise ConfigError(f"{what} is not a {self.base.__module__}.{self.base.__qualname__} subclass")

    def add(self, name: str, member: T) -> T:
        """Register ``member`` as ``name``.

        Raises:
            TypeError: ``member`` is not a subclass of :attr:`base`.
            ValueError: ``name`` is taken by another definition.
        """
        try:
            self.check_member(member, repr(member))
        except ConfigError as exc:
            raise TypeError(str(exc)) from None
        old = self._members.get(name)
        if old is not None and _origin(self._origin(old)) != _origin(self._origin(member)):
            raise ValueError(f"{self.kind} name {name!r} is already registered to {_origin(self._origin(old))}")
        self._members[name] = member
        return member

    def register(self, name: str) -> Callable[[M], M]:
        """Decorator: register the decorated class as ``name``."""

        def deco(member: M) -> M:
            self.add(name, member)  # type: ignore[arg-type]
            return member

        return deco

    def load_plugins(self) -> list[str]:
        """Import the entry points of :attr:`group`, once per process; return the names that loaded.

        An entry point names a module that registers members, or a member itself (registered under the entry
        point's name). One that fails to import is logged as a warning and skipped.
        """
        if self._plugins is None:
            self._plugins = []
            for ep in entry_points(group=self.group):
                try:
                    obj = ep.load()
                    if not isinstance(obj, ModuleType) and ep.name not in self._members:
                        self.add(ep.name, obj)
                except Exception as exc:  # a broken third-party plug-in must not hide the built-in members
                    log.warning("%s plug-in %s (%s) failed to load: %s", self.kind, ep.name, ep.value, exc)
                    continue
                self._plugins.append(ep.name)
        return list(self._plugins)

    def lookup(self, name: Any) -> T:
        """The member ``name``, loading the plug-ins first if it is not registered yet.

        Raises:
            ConfigError: an unknown name, with the registered ones listed.
        """
        self._load_builtins()
        if name not in self._members:
            self.load_plugins()
        if name not in self._members:
            raise ConfigError(f"unknown {self.kind} {name!r}; registered {self.kind}s: {', '.join(sorted(self))}")
        return self._members[name]

    def resolve(self, spec: Mapping[str, Any]) -> tuple[T, dict[str, Any]]:
        """``(member, options)`` of a config ``{name: <registered name> | _target_: <import path>, **options}``.

        Raises:
            ConfigError: neither or both keys, an unknown name, a target that cannot be imported or is not a
                subclass of :attr:`base`.
        """
        kwargs = dict(spec)
        name, target = kwargs.pop("name", None), kwargs.pop("_target_", None)
        if (name is None) == (target is None):
            keys = sorted(spec)
            raise ConfigError(f"a {self.kind} config needs exactly one of 'name' or '_target_', got keys {keys}")
        if name is not None:
            return self.lookup(name), kwargs
        from hydra.utils import get_class  # Hydra's import rules for _target_, loaded only when one is given

        try:
            member = get_class(str(target))
        except Exception as exc:
            raise ConfigError(f"cannot import {self.kind} class {target!r}: {exc}") from None
        self.check_member(member, repr(str(target)))
        return member, kwargs  # type: ignore[return-value]

    def build(self, spec: Mapping[str, Any], *, ignore: tuple[str, ...] = ()) -> Any:
        """The member of :meth:`resolve` called with the options (keys in ``ignore`` dropped); an unknown option
        fails with the valid list."""
        member, kwargs = self.resolve(spec)
        kwargs = {k: v for k, v in kwargs.items() if k not in ignore}
        check_kwargs(member, kwargs, f"{self.kind} {getattr(member, '__name__', member)}")  # type: ignore[arg-type]
        return member(**kwargs)  # type: ignore[operator]
