"""Lazy public faces of the subject packages (the pattern of scikit-image's ``lazy_loader``).

``flume.tracking.measure_tracks`` and the other names of a subpackage's ``__all__`` are imported
from their module on first access (PEP 562 module ``__getattr__``): importing one module of a
subpackage does not load its siblings (and their OpenCV or SciPy), and ``import flume.tracking``
costs nothing until one of its names is used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

__all__ = ["attach"]


def attach(
    package: str, exports: dict[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """``__getattr__``, ``__dir__`` and ``__all__`` for the package ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict
        Public name -> the submodule that defines it (relative to ``package``).
    """

    def __getattr__(name: str) -> object:
        if name in exports:
            return getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__, sorted(exports)
