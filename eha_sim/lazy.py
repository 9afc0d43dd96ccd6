"""Exports a package imports on first use (PEP 562): a node that needs one rule module does
not load numba and scipy with the package (0.6 s of every process's start)."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def exports(package: str, where: dict[str, tuple[str, ...]]) -> tuple[list[str], Callable, Callable]:
    """(__all__, __getattr__, __dir__) of `package` for the names of each module in `where`."""
    module_of = {name: module for module, names in where.items() for name in names}
    assert len(module_of) == sum(map(len, where.values())), f"{package}: a name exported twice"

    def __getattr__(name: str):
        if name not in module_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(module_of[name]), name)

    names = sorted(module_of)

    def __dir__() -> list[str]:
        return sorted(set(names) | set(importlib.import_module(package).__dict__))

    return names, __getattr__, __dir__
