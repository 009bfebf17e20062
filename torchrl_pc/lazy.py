"""Names a package loads on first use (PEP 562), so importing one of its modules does
not import what its siblings need (torchrl, the collectors, torch for the deploy side).

Imports only :mod:`importlib`.
"""

from __future__ import annotations

from importlib import import_module

__all__ = ["lazy_names"]


def lazy_names(package: str, names: dict[str, str]):
    """The module-level ``__getattr__`` and ``__dir__`` of ``package`` for ``names``
    (public name -> the module that defines it).

    Examples
    --------
    >>> getattr_, dir_ = lazy_names("pkg", {"sqrt": "math"})
    >>> getattr_("sqrt")(4.0)
    2.0
    >>> getattr_("nope")
    Traceback (most recent call last):
    AttributeError: module 'pkg' has no attribute 'nope'
    """

    def __getattr__(name: str):
        if name in names:
            return getattr(import_module(names[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted([*vars(import_module(package)), *names])

    return __getattr__, __dir__
