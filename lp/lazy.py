"""Packages whose public names load on first use (PEP 562): ``import lp`` or ``import lp.scene.reading``
then imports no more than it needs.

A package's ``__init__`` keeps a dict ``{public name: the module that defines it}`` and sets
``__getattr__, __dir__ = lazy_names(__name__, names, __all__)``.
"""
from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_names"]


def lazy_names(package: str, names: dict, public) -> tuple:
    """The module-level ``__getattr__`` and ``__dir__`` of the package named ``package``: a name of
    ``names`` is imported from its module on first use and kept in the package's namespace; any
    other name raises AttributeError (so ``from package import submodule`` still imports the
    submodule). ``public``: the package's ``__all__``, listed by ``dir()``."""

    def __getattr__(name: str):
        """Load a public name from its module on first use (and keep it in the package's namespace)."""
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        """The package's names and its public names not loaded yet."""
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__
