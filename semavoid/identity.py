"""Cache identities derived from constructors: what an object was built with, as JSON-friendly values.

A feature method's identity is stored with its cached features (``features.h5``) and a file made with other
settings is refused; a mask source's keys the ``+SN`` caches; a matcher's goes to ``info.json`` and ``matches.h5``.
Written by hand, such a list forgets the argument added last and a stale cache is silently reused, so it is derived
instead: an :class:`Identified` subclass records every argument of its constructor as bound at construction
(defaults applied), and :meth:`Identified.identity` is the class name plus those values, nested objects giving their
own identity. Settings are therefore fixed at construction (an attribute changed afterwards is not seen).
"""

from __future__ import annotations

import enum
import functools
import hashlib
import inspect
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import PurePath
from typing import Any, ClassVar

import numpy as np

__all__ = ["Identified", "identity_of", "class_key"]

_ARGS = "_identity_args"


def class_key(cls: type) -> str:
    """The name of ``cls`` in an identity: its qualified name for semavoid's own classes (as earlier caches
    recorded them), prefixed by its module for any other, so a plug-in's class never shares a built-in's name."""
    own = cls.__module__ == "semavoid" or cls.__module__.startswith("semavoid.")
    return cls.__qualname__ if own else f"{cls.__module__}.{cls.__qualname__}"


def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.reshape(-1).view(np.uint8).tobytes())
    return h.hexdigest()


def _array(value: Any) -> np.ndarray | None:
    """``value`` as a numpy array if it is one or a torch tensor (torch is never imported here)."""
    if isinstance(value, np.ndarray):
        return value
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.Tensor):
        return value.detach().cpu().reshape(-1).contiguous().view(torch.uint8).numpy()  # bytes: bf16 too
    return None


def _data(value: Any) -> list[np.ndarray] | None:
    """The arrays of ``value`` when it is an array, a tensor or a non-empty sequence of them (video frames)."""
    one = _array(value)
    if one is not None:
        return [one]
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value):
        arrays = [_array(v) for v in value]
        return arrays if all(a is not None for a in arrays) else None  # type: ignore[return-value]
    return None


def _digest_of(value: Any, arrays: list[np.ndarray]) -> dict[str, Any]:
    shape = list(np.shape(value)) if _array(value) is not None else [len(value), *np.shape(value[0])]
    return {"sha1": _digest(arrays), "shape": shape}


def identity_of(value: Any) -> Any:
    """``value`` as JSON can hold it, for an identity.

    Numbers, strings, None and booleans stay; numpy scalars become Python numbers; paths, enums, torch devices and
    dtypes their string/value; mappings and sequences are converted item by item (sets sorted); an array or tensor
    (or a sequence of them, such as video frames) becomes ``{"sha1", "shape"}`` over its bytes; an object with an
    ``identity()`` gives that; a torch module without one gives its class (its owner records the weights' digest).

    Raises:
        TypeError: a value none of these covers (the owning class must normalise it in ``identity_value``).
    """
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, enum.Enum):
        return identity_of(value.value)
    if isinstance(value, PurePath):
        return str(value)
    arrays = _data(value)
    if arrays is not None:
        return _digest_of(value, arrays)
    if callable(getattr(value, "identity", None)) and not isinstance(value, type):
        return value.identity()
    if isinstance(value, Mapping):
        return {str(k): identity_of(v) for k, v in value.items()}
    if isinstance(value, Sequence):  # lists, tuples, OmegaConf's ListConfig
        return [identity_of(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((identity_of(v) for v in value), key=repr)
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, (torch.device, torch.dtype)):
        return str(value)
    if torch is not None and isinstance(value, torch.nn.Module):
        return {"class": class_key(type(value))}
    raise TypeError(f"{type(value).__name__} value {value!r:.80} has no identity; normalise it in identity_value")


def _recording(init: Callable[..., None]) -> Callable[..., None]:
    """``init`` that first records its bound arguments on the instance, unless a subclass constructor did."""
    sig = inspect.signature(init)

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        arguments = None
        if _ARGS not in self.__dict__:  # the most derived constructor records; its super().__init__ calls do not
            try:
                bound = sig.bind(self, *args, **kwargs)
            except TypeError:  # the constructor itself says what is wrong
                bound = None
            if bound is not None:
                bound.apply_defaults()
                arguments = dict(bound.arguments)
                arguments.pop(next(iter(sig.parameters)))  # self
                for name, p in sig.parameters.items():
                    if p.kind is p.VAR_KEYWORD:
                        arguments |= arguments.pop(name)
                self.__dict__[_ARGS] = arguments
        init(self, *args, **kwargs)
        # data (video frames, tensors) as its digest, once: the object keeps no reference to what it was fitted on
        for name, value in (arguments or {}).items():
            if (arrays := _data(value)) is not None:
                arguments[name] = _digest_of(value, arrays)  # type: ignore[index]

    __init__._records_identity = True  # type: ignore[attr-defined]
    return __init__


class Identified:
    """Mixin: :meth:`identity` derived from the constructor's arguments (every subclass's ``__init__`` records them).

    Subclasses write no ``identity()``; they normalise a value in :meth:`identity_value` where the argument as given
    is not what decides the output (a weight name -> the file it resolved to, ``None`` -> the default it stood for),
    and add in :meth:`identity_extra` what no argument holds (the digest of the weights as loaded).

    Attributes:
        identity_ignore: arguments that never change the output (``device``: where a network runs).
    """

    identity_ignore: ClassVar[frozenset[str]] = frozenset({"device"})

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None and not getattr(init, "_records_identity", False):
            cls.__init__ = _recording(init)  # type: ignore[method-assign]

    def identity_arguments(self) -> dict[str, Any]:
        """The constructor's arguments as bound at construction (defaults applied), less :attr:`identity_ignore`."""
        args = self.__dict__.get(_ARGS, {})
        return {k: v for k, v in args.items() if k not in self.identity_ignore}

    def identity(self) -> dict[str, Any]:
        """Everything that decides the output, JSON-friendly: ``{"class": name, <argument>: value, ...}`` plus
        :meth:`identity_extra`; two objects built with equal arguments have equal identities."""
        out: dict[str, Any] = {"class": class_key(type(self))}
        out |= {k: self.identity_value(k, v) for k, v in self.identity_arguments().items()}
        return out | self.identity_extra()

    def identity_value(self, name: str, value: Any) -> Any:
        """How constructor argument ``name`` enters the identity (default: :func:`identity_of` of its value)."""
        return identity_of(value)

    def identity_extra(self) -> dict[str, Any]:
        """What decides the output beyond the constructor's arguments (e.g. a digest of the loaded weights)."""
        return {}
