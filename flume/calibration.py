"""Image coordinates (px, rows downward) to physical coordinates (mm, z upward), and back.

``x_mm`` is streamwise, positive downstream, measured from the upstream edge of the full frame.
``z_mm`` is upward, from the flume bottom when the experiment gives ``bottom_row``, otherwise from
the mean bed line. ``depth_mm = h_b_mm - z_mm`` is positive into the bed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

__all__ = ["Calibration"]


@dataclass(frozen=True)
class Calibration:
    """Scale, frame rate and origins of one recording.

    Parameters
    ----------
    mm_per_px : float
        Image scale [mm/px].
    fps : float
        Frame rate [frames/s].
    flow_sign : int
        +1 when the flow goes towards increasing columns (left to right), -1 otherwise.
    frame_width_px : int
        Width of the full frame [px]; the upstream edge is column 0 (flow left to right) or
        ``frame_width_px - 1`` (right to left).
    origin_row_px : float
        Image row (full frame) of z = 0: the flume bottom, or the mean bed line.
    bed_row_px : float or None
        Image row of the mean bed line, when known.
    """

    mm_per_px: float
    fps: float
    flow_sign: int
    frame_width_px: int
    origin_row_px: float
    bed_row_px: float | None = None

    @classmethod
    def from_experiment(
        cls, exp, frame_width_px: int, bed_row_px: float | None = None
    ) -> Calibration:
        """Calibration of an experiment; ``bed_row_px`` is needed when it gives no ``bottom_row``.

        Raises
        ------
        ValueError
            If neither ``recording.bottom_row`` nor the bed line is known.
        """
        rec = exp.recording
        origin = rec.bottom_row if rec.bottom_row is not None else bed_row_px
        if origin is None:
            raise ValueError(
                f"{exp.path or exp.name}: z needs an origin: give recording.bottom_row in the "
                "experiment file or detect the bed line first (python -m flume lines)"
            )
        return cls(
            mm_per_px=rec.mm_per_px,
            fps=rec.fps,
            flow_sign=rec.flow_sign,
            frame_width_px=int(frame_width_px),
            origin_row_px=float(origin),
            bed_row_px=None if bed_row_px is None else float(bed_row_px),
        )

    @property
    def h_b_mm(self) -> float:
        """Elevation of the mean bed line [mm] (0 when z is measured from it); NaN if unknown."""
        if self.bed_row_px is None:
            return float("nan")
        return self.z_mm(self.bed_row_px).item()

    def x_mm(self, x_px: ArrayLike) -> np.ndarray:
        x = np.asarray(x_px, dtype=float)
        if self.flow_sign > 0:
            return x * self.mm_per_px
        return (self.frame_width_px - 1 - x) * self.mm_per_px

    def z_mm(self, y_px: ArrayLike) -> np.ndarray:
        return (self.origin_row_px - np.asarray(y_px, dtype=float)) * self.mm_per_px

    def row_of_z(self, z_mm: ArrayLike) -> np.ndarray:
        """Image row [px] of an elevation z [mm]."""
        return self.origin_row_px - np.asarray(z_mm, dtype=float) / self.mm_per_px

    def depth_mm(self, y_px: ArrayLike) -> np.ndarray:
        return self.h_b_mm - self.z_mm(y_px)

    def t_s(self, frame: ArrayLike) -> np.ndarray:
        return np.asarray(frame, dtype=float) / self.fps

    def u_m_s(self, dx_px_per_frame: ArrayLike) -> np.ndarray:
        """Streamwise velocity [m/s], positive downstream, from a column displacement per frame."""
        return (
            self.flow_sign
            * np.asarray(dx_px_per_frame, dtype=float)
            * self.mm_per_px
            * 1e-3
            * self.fps
        )

    def to_physical(self, df: pd.DataFrame) -> pd.DataFrame:
        """A copy of a pixel table (``frame``, ``x_px``, ``y_px``) with ``t_s``, ``x_mm``, ``z_mm``
        and, when the bed line is known, ``depth_mm`` added. The input is not modified."""
        out = df.copy()
        if "frame" in out:
            out["t_s"] = self.t_s(out["frame"].to_numpy())
        out["x_mm"] = self.x_mm(out["x_px"].to_numpy())
        out["z_mm"] = self.z_mm(out["y_px"].to_numpy())
        if self.bed_row_px is not None:
            out["depth_mm"] = self.h_b_mm - out["z_mm"]
        return out
