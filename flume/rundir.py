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


#: table formats of :class:`TableWriter` and :func:`read_table`, by file suffix
TABLE_SUFFIXES = (".csv", ".parquet")


class TableWriter:
    """A table written in chunks, atomically: rows are appended as they come (an hour of
    ``--mode all`` tracks is ~10^8 rows, more than memory), the file appears under its name only
    when :meth:`close` succeeds.

    Parameters
    ----------
    path : str or Path
        ``.csv`` or ``.parquet`` (Parquet needs the optional ``pyarrow``: ``pip install
        ".[parquet]"``; columnar and compressed, for tables that outgrow CSV).
    float_format : str
        CSV float format (as :func:`write_csv`).

    Examples
    --------
    >>> with TableWriter(run / "tracks.parquet") as w:   # doctest: +SKIP
    ...     for chunk in chunks:
    ...         w.write(chunk)
    """

    def __init__(self, path: str | Path, *, float_format: str = "%.10g") -> None:
        self.path = Path(path)
        self.format = self.path.suffix.lower()
        if self.format not in TABLE_SUFFIXES:
            raise ValueError(
                f"{self.path}: unknown table format {self.format!r}; expected one of "
                f"{', '.join(TABLE_SUFFIXES)}"
            )
        if self.format == ".parquet":
            _pyarrow(self.path)
        self.float_format = float_format
        self.rows = 0
        self._ctx = atomic_write(self.path, "wb")
        self._fh = self._ctx.__enter__()
        self._parquet = None
        self._columns: list[str] | None = None

    def write(self, df: pd.DataFrame) -> None:
        """Append the rows of ``df`` (the columns of the first chunk, in their order)."""
        if self._columns is None:
            self._columns = list(df.columns)
        elif list(df.columns) != self._columns:
            raise ValueError(
                f"{self.path}: chunk columns {list(df.columns)}; expected {self._columns}"
            )
        if self.format == ".csv":
            text = df.to_csv(index=False, header=self.rows == 0, float_format=self.float_format)
            self._fh.write(text.encode("utf-8"))
        else:
            pa, pq = _pyarrow(self.path)
            table = pa.Table.from_pandas(df, preserve_index=False)
            if self._parquet is None:
                self._parquet = pq.ParquetWriter(self._fh, table.schema)
            self._parquet.write_table(table)
        self.rows += len(df)

    def close(self, columns: list[str] | None = None) -> Path:
        """Finish the file (an empty table with ``columns`` when nothing was written)."""
        if self.rows == 0 and self._parquet is None:
            import pandas as pd  # lazy: pandas (0.5 s to import) only when a table is written

            self.write(pd.DataFrame(columns=columns or self._columns or []))
        if self._parquet is not None:
            self._parquet.close()
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self, exc: BaseException) -> None:
        """Drop the temporary file (nothing appears under ``path``)."""
        if self._parquet is not None:  # closed first: its finaliser would write to a closed file
            with contextlib.suppress(Exception):
                self._parquet.close()
            self._parquet = None
        self._ctx.__exit__(type(exc), exc, exc.__traceback__)

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, et, exc, tb) -> None:
        if exc is None:
            self.close()
        else:
            with contextlib.suppress(BaseException):
                self.abort(exc)


def _pyarrow(path: Path):
    try:
        import pyarrow as pa  # lazy: optional dependency, only for Parquet tables
        import pyarrow.parquet as pq  # lazy: as above
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            f"{path}: Parquet tables need pyarrow (pip install pyarrow, or the 'parquet' extra); "
            "or write CSV"
        ) from exc
    return pa, pq


def read_table(path: str | Path) -> pd.DataFrame:
    """A table written by :func:`write_csv` or :class:`TableWriter`: ``X.csv`` or, when the
    CSV is absent, ``X.parquet`` beside it (and the other way round)."""
    import pandas as pd  # lazy: pandas (0.5 s to import) only when a table is read

    path = Path(path)
    for p in (path, *(path.with_suffix(s) for s in TABLE_SUFFIXES if s != path.suffix)):
        if p.exists():
            if p.suffix == ".parquet":
                _pyarrow(p)
                return pd.read_parquet(p)
            return pd.read_csv(p)
    raise FileNotFoundError(
        f"{path} does not exist (nor as {', '.join(TABLE_SUFFIXES)}); run the stage that "
        "writes it first"
    )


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
        """The table ``name`` (``X.csv``, or ``X.parquet`` when written as Parquet)."""
        return read_table(self.path / name)

    def table_exists(self, name: str) -> bool:
        """Whether the table ``name`` exists as CSV or Parquet."""
        p = self.path / name
        return any(p.with_suffix(s).exists() for s in TABLE_SUFFIXES)

    def record_bad_frames(self, stage: str, recording: Any) -> None:
        """With the ``"skip"`` bad-frames policy, the frames ``recording`` left out as gaps
        (:attr:`flume.io.FrameSequence.bad_frames`), merged over the stages into ``bad_frames``
        of ``settings.json`` and ``summary.json``: ``policy``, ``frames`` (sorted indices),
        ``count``, ``max`` (the limit) and ``reasons`` (index -> why, in ``settings.json``).
        Nothing is written under the ``"fail"`` policy (a bad frame stopped the stage)."""
        if getattr(recording, "bad_frames_policy", "fail") != "skip":
            return
        with _LOCK:
            current = self._load("settings.json").get("bad_frames") or {}
            reasons = {int(k): v for k, v in (current.get("reasons") or {}).items()}
            reasons.update({int(k): v for k, v in recording.bad_frames.items()})
            stages = sorted(set(current.get("stages", [])) | {stage})
            entry = {
                "policy": "skip",
                "frames": sorted(reasons),
                "count": len(reasons),
                "max": int(recording.max_bad_frames()),
                "stages": stages,
            }
        self._merge("settings.json", {"bad_frames": entry | {"reasons": reasons}})
        self._merge("summary.json", {"bad_frames": entry})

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
