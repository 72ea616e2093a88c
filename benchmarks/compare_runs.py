"""Compare the CSV and JSON values of two output folders (run directories, demos, campaigns).

    python benchmarks/compare_runs.py BEFORE AFTER [--rtol 1e-9] [--atol 1e-12] [--all]

Every ``*.csv`` and ``*.json`` file under BEFORE is compared with the file of the same relative path
under AFTER (files present on one side only are differences too). Numbers must agree to round-off
(``|a - b| <= atol + rtol |b|``, NaN equal to NaN, JSON null equal to NaN); everything else exactly.
Left out, since they differ between any two runs: time stamps (``finished_at``, ...), timings
(``stage_seconds``, ``*_seconds``, ``*wall_time_s``, ``wall_s``, campaign ``seconds``), package versions
(``versions``), and the two folders' own absolute paths (each replaced by ``<ROOT>`` in strings).

Prints every difference (per CSV column: the number of differing rows, the largest differences and
the first rows; ``--all`` prints every differing cell) and exits with status 1 if there is any, 0
otherwise. Image frames (PNG, TIFF) and figures are not compared.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

#: JSON keys whose values are time stamps, timings or versions
IGNORED_KEYS = re.compile(
    r"^(finished_at|started_at|created|generated_at|timestamp|date|versions|stage_seconds|"
    r"seconds|elapsed_s|wall_s|.*_seconds|.*wall_time_s)$"
)


def _is_number(v) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool))


def _py(v):
    """A NumPy scalar as the Python value (for printing)."""
    return v.item() if isinstance(v, np.generic) else v


def _num_equal(a, b, rtol: float, atol: float) -> bool:
    a = math.nan if a is None else float(a)
    b = math.nan if b is None else float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= atol + rtol * abs(b)


class Comparison:
    """Collects the differences between the folders ``a`` and ``b``."""

    def __init__(self, a: Path, b: Path, rtol: float, atol: float, show_all: bool):
        self.a, self.b = a, b
        self.rtol, self.atol, self.show_all = rtol, atol, show_all
        self.differences: list[str] = []
        # longest first, so that a folder inside the other is replaced by its own marker
        self._roots = sorted(
            {str(a), str(a.resolve()), str(b), str(b.resolve())}, key=len, reverse=True
        )

    def report(self, text: str) -> None:
        self.differences.append(text)
        print(text)

    def _strip_root(self, s: str) -> str:
        for r in self._roots:
            s = s.replace(r, "<ROOT>")
        return s

    # -- JSON ------------------------------------------------------------------------------------
    def json_values(self, where: str, x, y) -> None:
        if _is_number(x) and _is_number(y):
            if not _num_equal(x, y, self.rtol, self.atol):
                self.report(f"{where}: {x!r} != {y!r}")
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y), key=str):
                if IGNORED_KEYS.match(str(k)):
                    continue
                if k not in y:
                    self.report(f"{where}.{k}: only in {self.a.name or self.a}")
                elif k not in x:
                    self.report(f"{where}.{k}: only in {self.b.name or self.b}")
                else:
                    self.json_values(f"{where}.{k}", x[k], y[k])
            return
        if isinstance(x, list) and isinstance(y, list):
            if len(x) != len(y):
                self.report(f"{where}: {len(x)} items != {len(y)} items")
                return
            if x and all(_is_number(v) for v in x + y):  # a vector: one line, as a CSV column
                a = np.array([math.nan if v is None else v for v in x], float)
                b = np.array([math.nan if v is None else v for v in y], float)
                self._vector(where, "items", a, b)
                return
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                self.json_values(f"{where}[{i}]", u, v)
            return
        if isinstance(x, str) and isinstance(y, str):
            x, y = self._strip_root(x), self._strip_root(y)
        if x != y:
            self.report(f"{where}: {x!r} != {y!r}")

    def json_file(self, rel: str) -> None:
        x = json.loads((self.a / rel).read_text(encoding="utf-8"))
        y = json.loads((self.b / rel).read_text(encoding="utf-8"))
        self.json_values(rel, x, y)

    # -- CSV -------------------------------------------------------------------------------------
    def csv_file(self, rel: str) -> None:
        try:
            x = pd.read_csv(self.a / rel)
            y = pd.read_csv(self.b / rel)
        except pd.errors.EmptyDataError:
            ex, ey = ((p / rel).stat().st_size == 0 for p in (self.a, self.b))
            if ex != ey:
                self.report(f"{rel}: empty on one side only")
            return
        if list(x.columns) != list(y.columns):
            only_x = [c for c in x.columns if c not in y.columns]
            only_y = [c for c in y.columns if c not in x.columns]
            self.report(
                f"{rel}: columns differ (only before: {only_x}, only after: {only_y}, "
                f"order {list(x.columns) if not (only_x or only_y) else 'n/a'})"
            )
        if len(x) != len(y):
            self.report(f"{rel}: {len(x)} rows != {len(y)} rows")
            return
        for c in [c for c in x.columns if c in y.columns]:
            self._column(rel, c, x[c], y[c])

    def _column(self, rel: str, c: str, u: pd.Series, v: pd.Series) -> None:
        numeric = pd.api.types.is_numeric_dtype(u) and pd.api.types.is_numeric_dtype(v)
        numeric = numeric and not (pd.api.types.is_bool_dtype(u) or pd.api.types.is_bool_dtype(v))
        if numeric:
            a, b = u.to_numpy(float), v.to_numpy(float)
            same = np.isclose(a, b, rtol=self.rtol, atol=self.atol, equal_nan=True)
        else:
            a = u.astype(str).map(self._strip_root).to_numpy()
            b = v.astype(str).map(self._strip_root).to_numpy()
            same = a == b
        self._vector(f"{rel}: column {c!r}", "rows", a, b, same)

    def _vector(self, where: str, what: str, a: np.ndarray, b: np.ndarray, same=None) -> None:
        """Report the differing entries of two equally long vectors in one line."""
        numeric = same is None or a.dtype.kind == "f"
        if same is None:
            same = np.isclose(a, b, rtol=self.rtol, atol=self.atol, equal_nan=True)
        bad = np.flatnonzero(~same)
        if not bad.size:
            return
        head = f"{where}: {bad.size} of {len(a)} {what} differ"
        if numeric:
            with np.errstate(invalid="ignore"):
                d = np.abs(a[bad] - b[bad])
                rel_d = d / np.maximum(np.abs(b[bad]), 1e-300)
            if np.isfinite(d).any():
                head += f" (max |diff| {np.nanmax(d):.3g}, max rel {np.nanmax(rel_d):.3g})"
        rows = bad if self.show_all else bad[:5]
        cells = ", ".join(f"[{i}]: {_py(a[i])!r} -> {_py(b[i])!r}" for i in rows)
        self.report(f"{head}; {cells}" + ("" if self.show_all or bad.size <= 5 else ", ..."))

    # -- folders ---------------------------------------------------------------------------------
    def folders(self) -> None:
        def files(root: Path) -> set[str]:
            return {
                str(p.relative_to(root))
                for ext in ("*.csv", "*.json")
                for p in root.rglob(ext)
                if p.is_file()
            }

        fa, fb = files(self.a), files(self.b)
        for rel in sorted(fa - fb):
            self.report(f"{rel}: only in {self.a}")
        for rel in sorted(fb - fa):
            self.report(f"{rel}: only in {self.b}")
        for rel in sorted(fa & fb):
            try:
                if rel.endswith(".json"):
                    self.json_file(rel)
                else:
                    self.csv_file(rel)
            except (ValueError, OSError) as exc:
                self.report(f"{rel}: cannot compare: {exc}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="reference folder")
    parser.add_argument("after", type=Path, help="folder compared with it")
    parser.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (1e-9)")
    parser.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (1e-12)")
    parser.add_argument("--all", action="store_true", help="print every differing CSV cell")
    args = parser.parse_args(argv)
    for p in (args.before, args.after):
        if not p.is_dir():
            parser.error(f"{p} is not a folder")
    cmp = Comparison(args.before, args.after, args.rtol, args.atol, args.all)
    cmp.folders()
    n = len(cmp.differences)
    print(f"{n} difference(s) between {args.before} and {args.after}" if n else "no difference")
    return 1 if n else 0


if __name__ == "__main__":
    sys.exit(main())
