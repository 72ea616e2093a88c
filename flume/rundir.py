"""The run directory: where one processing of one recording writes its results.

Everything is written atomically (a temporary file in the same folder, then :func:`os.replace`), so an
interrupted run never leaves a half-written file, and nothing is overwritten unless asked
(``force=True``, the CLI's ``--force``). Each stage records its options in ``settings.json`` next to
the resolved experiment settings and the package versions, so a figure can be traced back to the
settings that made it.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import tempfile
import threading
from collections.abc import Iterable
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flume.jsonsafe import sanitize_json

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "OutputExistsError",
    "RunDir",
    "atomic_write",
    "package_versions",
    "read_json",
    "sanitize_json",
    "write_csv",
    "write_json",
]

_LOCK = threading.Lock()
#: "no default given" for :meth:`RunDir.read_json`
_REQUIRED = object()


class OutputExistsError(FileExistsError):
    """An output that exists already and would be overwritten without ``force``."""


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **kwargs):
    """Open a temporary file next to ``path``; on success it replaces ``path`` in one step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            # ENOSPC, EIO, EDQUOT on write or fsync name no file: name the one not written
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically; NaN becomes null."""
    text = json.dumps(sanitize_json(data), indent=2, allow_nan=False)
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text + "\n")
    return Path(path)


def read_json(path: str | Path, default: Any = _REQUIRED) -> Any:
    """The content of the JSON file ``path``; ``default`` when it does not exist (if given).

    Raises
    ------
    FileNotFoundError
        If the file is missing and no default is given.
    ValueError
        If the file is not valid JSON, naming it.
    """
    path = Path(path)
    if default is not _REQUIRED and not path.exists():
        return default
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from exc


def write_csv(path: str | Path, df: pd.DataFrame, *, float_format: str = "%.10g") -> Path:
    """Write a DataFrame as CSV without its index, atomically."""
    with atomic_write(path, "w", encoding="utf-8", newline="") as fh:
        df.to_csv(fh, index=False, float_format=float_format)
    return Path(path)


def package_versions() -> dict[str, str]:
    """Versions of Python, this toolkit and the libraries the numbers depend on."""
    out = {"python": platform.python_version()}
    for name in (
        "flume-segregation",
        "numpy",
        "scipy",
        "pandas",
        "opencv-python-headless",
        "scikit-image",
        "trackpy",
        "matplotlib",
    ):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


class RunDir:
    """One run directory (``RUN/``) and the rules for writing into it.

    Parameters
    ----------
    path : str or Path
        The folder; created if missing.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path).expanduser().resolve()
        #: the path as it was given, for messages
        self.display = str(path)
        self.path.mkdir(parents=True, exist_ok=True)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    @property
    def figures_dir(self) -> Path:
        d = self.path / "figures"
        d.mkdir(exist_ok=True)
        return d

    def exists(self, name: str) -> bool:
        return (self.path / name).exists()

    def check_writable(self, names: Iterable[str], force: bool = False) -> None:
        """Refuse to go on when an output exists already and ``force`` is not set.

        Raises
        ------
        OutputExistsError
            Naming the files that exist and the way out (``--force``).
        """
        if force:
            return
        present = [n for n in names if (self.path / n).exists()]
        if present:
            raise OutputExistsError(
                f"{self.path}: {', '.join(present)} exist(s) already; use --force (force=True) to "
                "overwrite, or choose another --out folder"
            )

    def write_json(self, name: str, data: Any) -> Path:
        return write_json(self.path / name, data)

    def read_json(self, name: str, default: Any = _REQUIRED) -> Any:
        """:func:`read_json` of the file ``name`` of the run directory."""
        return read_json(self.path / name, default)

    def require(self, name: str, stage: str) -> Path:
        """The path of ``name``, which the stage ``stage`` writes.

        Raises
        ------
        FileNotFoundError
            If it does not exist, naming the file and the stage to run first.
        """
        path = self.path / name
        if not path.exists():
            raise FileNotFoundError(
                f"{path} not found; it is written by the {stage} stage "
                f"(python -m flume {stage} EXPERIMENT --out {self.display})"
            )
        return path

    def write_csv(self, name: str, df: pd.DataFrame) -> Path:
        return write_csv(self.path / name, df)

    def read_csv(self, name: str) -> pd.DataFrame:
        path = self.path / name
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist; run the stage that writes it first")
        import pandas as pd  # pandas (0.5 s to import) only when a table is read: keeps the CLI fast

        return pd.read_csv(path)

    def update_summary(self, entries: dict[str, Any]) -> dict[str, Any]:
        """Merge ``entries`` into ``summary.json`` (other stages' keys are kept)."""
        return self._merge("summary.json", entries)

    def record_stage(self, stage: str, options: dict[str, Any], exp=None) -> dict[str, Any]:
        """Record a stage's options (and the resolved experiment) in ``settings.json``."""
        stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
        entries: dict[str, Any] = {"versions": package_versions()}
        if exp is not None:
            entries["experiment"] = exp.to_dict()
            entries["experiment_file"] = str(exp.path) if exp.path is not None else None
        with _LOCK:
            current = self._load("settings.json")
            stages = current.get("stages", {})
            stages[stage] = {"options": options, "finished_at": stamp}
            entries["stages"] = stages
        return self._merge("settings.json", entries)

    def _load(self, name: str) -> dict[str, Any]:
        path = self.path / name
        data = self.read_json(name, default={})
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a JSON object")
        return data

    def _merge(self, name: str, entries: dict[str, Any]) -> dict[str, Any]:
        with _LOCK:
            data = self._load(name)
            data.update(entries)
            write_json(self.path / name, data)
        return data
