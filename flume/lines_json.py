"""``lines.json``, typed: the one reader of the lines stage's output, used by every stage.

The ``lines`` stage writes the dict of :func:`flume.lines.measure.measure_lines`; the other stages
read the few numbers they need through :class:`Lines`, whose properties check each key when it is
read (a stage that needs only the water depth does not fail on a missing bed line) and name the
file and the key in the error.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["LINES_FILE", "Lines", "read_lines"]

#: the file the lines stage writes into the run directory
LINES_FILE = "lines.json"


@dataclass(frozen=True)
class Lines:
    """The water line and the bed line of one recording, as ``lines.json`` holds them.

    Attributes
    ----------
    data : dict
        The whole content of ``lines.json`` (see :func:`flume.lines.measure.measure_lines`).
    source : str
        Where it was read from (the file path, or a description), for error messages.
    """

    data: dict[str, Any]
    source: str = field(default=LINES_FILE)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = LINES_FILE) -> Lines:
        """Wrap the content of ``lines.json`` (a JSON object) read from ``source``."""
        if not isinstance(data, dict):
            raise ValueError(
                f"{source}: expected a JSON object with h_b_mm (mm), got {type(data).__name__}"
            )
        return cls(data, source)

    def _line_row(self, line: str, *, required: bool) -> float | None:
        rec = self.data.get(line)
        value = rec.get("row_mean") if isinstance(rec, dict) else None
        if value is None:
            if not required:
                return None
            raise ValueError(
                f"{self.source}: no {line}.row_mean; expected the output of the lines stage "
                "(rerun 'python -m flume lines --force')"
            )
        try:
            return float(value)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{self.source}: {line}.row_mean = {value!r}; expected a row [px]"
            ) from exc

    @property
    def bed_row_px(self) -> float:
        """Mean bed-line row [px, full frame, rows downward]."""
        return self._line_row("bed_line", required=True)

    @property
    def bed_definition(self) -> str:
        """What the bed line is: ``"half-solid-fraction"`` (the default since it was written
        down) or ``"enduring-contact"`` (the thesis' limit; also every ``lines.json`` written
        before the key existed)."""
        rec = self.data.get("bed_line")
        value = rec.get("definition") if isinstance(rec, dict) else None
        return "enduring-contact" if value is None else str(value)

    @property
    def water_row_px(self) -> float | None:
        """Mean water-line row [px, full frame], or None when ``lines.json`` has none."""
        return self._line_row("water_line", required=False)

    @property
    def h_b_mm(self) -> float:
        """Bed-line elevation h_b [mm] in the run's z origin."""
        if self.data.get("h_b_mm") is None:
            raise ValueError(
                f"{self.source} has no 'h_b_mm' (keys: {sorted(self.data)}); run the lines stage"
            )
        h_b = float(self.data["h_b_mm"])
        if not math.isfinite(h_b):
            raise ValueError(
                f"{self.source}: h_b_mm = {self.data['h_b_mm']!r}; expected a bed-line elevation"
            )
        return h_b

    @property
    def h_w_mm(self) -> float:
        """Water depth h_w above the bed line [mm]."""
        h = self.data.get("h_w_mm")
        if h is None or not math.isfinite(float(h)):
            raise ValueError(
                f"{self.source}: key 'h_w_mm' is missing or not finite ({h!r}); rerun lines"
            )
        return float(h)

    @property
    def h_w_std_mm(self) -> float | None:
        """Standard deviation of h_w [mm], or None when not finite or missing."""
        std = self.data.get("h_w_std_mm")
        return None if std is None or not math.isfinite(float(std)) else float(std)


def read_lines(path: str | Path) -> Lines:
    """Read ``lines.json`` at ``path``.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not valid JSON or not a JSON object, naming the file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from exc
    return Lines.from_dict(data, str(path))
