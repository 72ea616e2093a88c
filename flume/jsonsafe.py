"""Values as plain JSON types: the one JSON sanitiser of the toolkit.

It lives apart from :mod:`flume.rundir` so that algorithm modules (which never import the run
directory) return the same JSON-ready summaries that the run directory writes.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

__all__ = ["sanitize_json"]


def sanitize_json(value: Any) -> Any:
    """``value`` as plain JSON types: the one JSON sanitiser of the toolkit.

    NumPy scalars and arrays become Python numbers and lists, tuples lists, paths strings, objects
    with ``to_dict()`` and dataclasses dicts; NaN and infinities (not JSON) become None.

    Raises
    ------
    TypeError
        For a value JSON cannot hold, naming its type.
    """
    if value is None or isinstance(value, str | bool):
        return value
    # imported here, not at the top: the command line starts without NumPy (it is loaded by then
    # whenever a NumPy value can exist)
    import numpy as np

    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {
            (int(k) if isinstance(k, np.integer) else k): sanitize_json(v) for k, v in value.items()
        }
    if isinstance(value, list | tuple):
        return [sanitize_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return sanitize_json(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):
        return sanitize_json(value.to_dict())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return sanitize_json(dataclasses.asdict(value))
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
