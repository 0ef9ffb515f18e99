"""Names of a package loaded on first use (PEP 562 module ``__getattr__``), written once for ``agents`` and
``agents.rl``: ``import agents`` then imports no PyTorch, and the ``asp-gym`` command starts fast."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str], namespace: dict[str, Any], *, submodules: bool = False
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names load on first use.

    :param package: the package's dotted name (``__name__``).
    :param exports: public name -> dotted name of the module that defines it.
    :param namespace: the package's ``globals()``; a loaded name is stored there, so the next access is a
        plain attribute lookup.
    :param submodules: also resolve ``package.<name>`` to the submodule ``<name>`` when it is not in
        ``exports`` (``agents.metrics``).
    :returns: ``(__getattr__, __dir__)``, to assign at the package's top level; ``__dir__`` lists the
        namespace and ``namespace["__all__"]``.
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            if submodules:
                try:
                    return importlib.import_module(f"{package}.{name}")
                except ModuleNotFoundError as exc:
                    if exc.name != f"{package}.{name}":
                        raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
