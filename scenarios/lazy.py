"""Package namespaces that import a submodule only when one of its names is first used.

A stage's ``__init__`` re-exports its public names, but importing them all eagerly makes every
command pay for every dependency (numpy, shapely, pandas, plotly, JSBSim) before it does any
work. PEP 562 lets a package define ``__getattr__``: the package lists which submodule defines
each name, and the submodule is imported on first access, then the name is cached on the
package so later lookups are plain attribute reads.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package``.

    ``exports`` maps a submodule (relative, e.g. ``".loader"``) to the names it defines that
    the package re-exports.
    """
    where = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *where})

    return __getattr__, __dir__, sorted(where)
