"""The ground truth of a synthetic scene: intruder and bead tables, lines, velocity profiles.

The methods of :class:`~data_synthetic.scene.Scene` that say what a perfect pipeline would
measure (see the module docstring of :mod:`data_synthetic.scene` for what each truth means). They
live apart from the rendering so that the scene module stays about the image.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import pandas as pd

__all__ = ["SceneTruth"]

_BEAD_COLUMNS = [
    "frame",
    "bead_id",
    "x_px",
    "y_px",
    "diameter_px",
    "visible_fraction",
    "is_intruder",
]


class SceneTruth:
    """Ground-truth tables of a :class:`~data_synthetic.scene.Scene` (mixed into it)."""

    def truth_intruder(self) -> pd.DataFrame:
        """Exact intruder centre per frame.

        Columns: ``frame``, ``t_s``, ``x_px``, ``y_px``, ``x_mm``, ``z_mm``, ``depth_mm``
        (below the bed line), ``diameter_px``, ``visible_fraction``, ``stage``
        (``plateau``, ``rise`` or ``surface``). Empty if the scene has no intruder.
        """
        p = self.params
        cols = [
            "frame",
            "t_s",
            "x_px",
            "y_px",
            "x_mm",
            "z_mm",
            "depth_mm",
            "diameter_px",
            "visible_fraction",
            "stage",
        ]
        if not p.intruder:
            return pd.DataFrame({c: [] for c in cols})
        return self._truth_intruder_df.copy()

    @cached_property
    def _truth_intruder_df(self) -> pd.DataFrame:
        p = self.params
        f = np.arange(p.n_frames)
        x, y, depth = self._intruder_all
        d = np.full(f.size, p.d_l_px)
        if np.any(self.bfront) or (p.intruder_contacts and p.front_overlap):
            vis = np.array(
                [
                    self._visible(
                        x[i : i + 1], y[i : i + 1], d[:1], self.contacts(i)[:3], fine=True
                    )[0]
                    for i in f
                ]
            )
        else:
            vis = self._visible(x, y, d, None)
        t = f / p.fps
        stage = np.where(t <= p.plateau_s, "plateau", np.where(depth > 1e-9, "rise", "surface"))
        return pd.DataFrame(
            {
                "frame": f,
                "t_s": t,
                "x_px": x,
                "y_px": y,
                "x_mm": self._x_mm(x),
                "z_mm": self._z_mm(y),
                "depth_mm": depth,
                "diameter_px": d,
                "visible_fraction": vis,
                "stage": stage,
            }
        )

    def truth_beads(self) -> pd.DataFrame:
        """Every opaque bead (intruder = ``bead_id`` 0, bed beads 1, 2, ...) in every frame where
        part of it is inside the frame.

        Columns: ``frame``, ``bead_id``, ``x_px``, ``y_px``, ``diameter_px``, ``visible_fraction``,
        ``is_intruder``; sorted by frame, then bead_id. :meth:`iter_truth_beads` yields the same
        rows in blocks of frames, for long recordings.
        """
        parts = list(self.iter_truth_beads())
        if not parts:
            return pd.DataFrame({c: [] for c in _BEAD_COLUMNS})
        return pd.concat(parts, ignore_index=True)

    def iter_truth_beads(self, frames_per_block: int | None = None):
        """Yield :meth:`truth_beads` in DataFrames of consecutive frames (bounded memory)."""
        p = self.params
        idx = self.opaque_idx
        if not p.intruder and idx.size == 0:
            return
        n_opq = idx.size + int(p.intruder)
        chunk = frames_per_block or max(1, 200_000 // n_opq)
        ids = np.arange(1, idx.size + 1)
        y, d, v = self.by[idx], self.bd[idx], self.bv[idx]
        front = np.any(self.bfront)
        ti = self._truth_intruder_df if p.intruder else None
        for f0 in range(0, p.n_frames, chunk):
            f = np.arange(f0, min(f0 + chunk, p.n_frames))
            x = np.mod(self.bx0[idx][None, :] + v[None, :] * f[:, None] + self.margin, self.period)
            x -= self.margin
            yy, dd = np.broadcast_to(y, x.shape), np.broadcast_to(d, x.shape)
            if not idx.size:
                vis = np.zeros(x.shape)
            elif front:
                vis = np.stack(
                    [
                        self._visible(x[k], y, d, self.contacts(int(fk))[:3])
                        for k, fk in enumerate(f)
                    ]
                )
            else:
                vis = self._visible(x, yy, dd, None)
            keep = vis > 0
            block = pd.DataFrame(
                {
                    "frame": np.broadcast_to(f[:, None], x.shape)[keep],
                    "bead_id": np.broadcast_to(ids, x.shape)[keep],
                    "x_px": x[keep],
                    "y_px": yy[keep],
                    "diameter_px": dd[keep],
                    "visible_fraction": vis[keep],
                    "is_intruder": False,
                }
            )
            if ti is not None:
                t = ti.iloc[f0 : f0 + len(f)]
                intr = pd.DataFrame(
                    {
                        "frame": t["frame"].to_numpy(),
                        "bead_id": 0,
                        "x_px": t["x_px"].to_numpy(),
                        "y_px": t["y_px"].to_numpy(),
                        "diameter_px": t["diameter_px"].to_numpy(),
                        "visible_fraction": t["visible_fraction"].to_numpy(),
                        "is_intruder": True,
                    }
                )
                block = pd.concat([intr, block], ignore_index=True)
            yield block.sort_values(["frame", "bead_id"], kind="stable").reset_index(drop=True)[
                _BEAD_COLUMNS
            ]

    def truth_lines(self) -> dict:
        """Water line, bed line and flume bottom.

        Returns
        -------
        dict
            ``water_line_rows``: function ``frame -> (width_px,) ndarray`` of rows [px];
            ``water_row_mean`` [px] (prescribed mean level); ``water_rows_time_mean``
            ((width_px,) mean over the recording); ``bed_row`` [px]; ``bottom_row`` [px] and
            ``bottom_visible``; ``h_w_mm``, ``h_b_mm`` (bed line in the truth z origin),
            ``z_origin`` (``"bottom"`` or ``"bed_line"``); the wave parameters.
        """
        p = self.params
        n = p.n_frames
        step = max(1, n // 2000)
        mean_rows = np.mean([self.water_line_rows(i) for i in range(0, n, step)], axis=0)
        return {
            "water_line_rows": self.water_line_rows,
            "water_row_mean": float(p.water_row_px),
            "water_rows_time_mean": mean_rows,
            "bed_row": float(self.bed_row),
            "bottom_row": float(self.bottom_row),
            "bottom_visible": bool(p.bottom_visible),
            "h_w_mm": float(p.h_w_mm),
            "h_b_mm": float(self._z_mm(self.bed_row)),
            "z_origin": "bottom" if p.bottom_visible else "bed_line",
            "waves": [
                {
                    "amplitude_px": float(a),
                    "wavelength_mm": float(lw),
                    "speed_mm_s": float(c),
                    "phase_rad": float(ph),
                }
                for a, lw, c, ph in zip(
                    self.wave_amp_px, self.wave_len_mm, self.wave_speed_mm_s, self.wave_phase
                )
            ],
        }

    def solid_fraction_profile(self, step_px: float = 0.25) -> pd.DataFrame:
        """Time-averaged solid fraction of the bed through the flume width, row by row.

        Every bead keeps its row and moves streamwise around a periodic scene, so the time
        average at a row equals the average along the period: the chord lengths of the beads
        crossing the row (every layer, the saltating and opaque beads, not the intruder) over the
        period times the number of layers.

        Parameters
        ----------
        step_px : float
            Row spacing [px].

        Returns
        -------
        DataFrame
            ``y_px`` (rows from the top of the frame to the flume bottom or the frame's lower
            edge) and ``solid_fraction`` (0-1).
        """
        stop = min(self.bottom_row, self.H - 0.5)
        y = np.arange(-0.5, stop, float(step_px))
        r = self.bd / 2
        phi = np.zeros(len(y))
        for k in range(0, len(y), 256):  # rows in blocks: rows x beads stays small
            yy = y[k : k + 256, None]
            ch = 2 * np.sqrt(np.clip(r[None, :] ** 2 - (yy - self.by[None, :]) ** 2, 0, None))
            phi[k : k + 256] = ch.sum(axis=1)
        phi /= self.period * self.n_layers
        return pd.DataFrame({"y_px": y, "solid_fraction": phi})

    @cached_property
    def half_solid_fraction(self) -> dict[str, float]:
        """The bed line by its definition: where the time-averaged solid fraction, seen through
        the flume width, falls to half its bulk value.

        The bulk value is the median solid fraction from one to four bead diameters below the
        mean top of the packing (``bed_row``, the old truth line), above the flume bottom; the
        line is the first row from the top where the fraction reaches half of it (linear between
        rows).

        Returns
        -------
        dict
            ``row_px`` [px], ``h_b_mm`` (its elevation in the truth z origin), ``bulk`` (the
            bulk solid fraction) and ``offset_ds`` (its depth below ``bed_row`` [d_s]).
        """
        p = self.params
        prof = self.solid_fraction_profile()
        y, phi = prof["y_px"].to_numpy(), prof["solid_fraction"].to_numpy()
        lo, hi = self.bed_row + p.d_s_px, self.bed_row + 4 * p.d_s_px
        hi = min(hi, self.bottom_row - 0.5 * p.d_s_px, self.H - 1.0)
        deep = (y >= lo) & (y <= max(hi, lo + 1))
        bulk = float(np.median(phi[deep]))
        k = int(np.argmax(phi >= 0.5 * bulk))
        if k == 0:
            row = float(y[0])
        else:
            t = (0.5 * bulk - phi[k - 1]) / (phi[k] - phi[k - 1])
            row = float(y[k - 1] + t * (y[k] - y[k - 1]))
        return {
            "row_px": row,
            "h_b_mm": float(self._z_mm(row)),
            "bulk": bulk,
            "offset_ds": float((row - self.bed_row) / p.d_s_px),
        }

    @property
    def half_solid_fraction_row(self) -> float:
        """Row of :attr:`half_solid_fraction` [px]."""
        return self.half_solid_fraction["row_px"]

    def truth_profile(self, z_mm=None) -> pd.DataFrame:
        """Exact grain velocity profile.

        Parameters
        ----------
        z_mm : array_like, optional
            Heights [mm] in the truth z origin; default: a 0.05 d_s grid from the lowest visible
            row to the water line.

        Returns
        -------
        DataFrame with ``z_mm``, ``depth_mm`` and ``u_m_s`` (positive downstream).
        """
        p = self.params
        if z_mm is None:
            z_lo = self._z_mm(min(self.H - 1, self.bottom_row))
            z_hi = self._z_mm(p.water_row_px)
            z_mm = np.arange(z_lo, z_hi + 1e-9, 0.05 * p.d_s_mm)
        z = np.atleast_1d(np.asarray(z_mm, float))
        depth = float(self._z_mm(self.bed_row)) - z
        return pd.DataFrame({"z_mm": z, "depth_mm": depth, "u_m_s": p.velocity_m_s(depth)})

    def truth_material_profile(self, z_mm=None) -> pd.DataFrame:
        """Area-weighted velocity of the grain material at each height.

        Every bead translates rigidly at the velocity of its centre (:meth:`truth_profile`), so
        at a height z the material seen in the image moves at the mean of its beads' centre
        velocities weighted by their chord at z. This is what an ideal pixel-resolution optical flow
        measures; within half a grain of the bed line, where no bead centre lies, it is slower than
        the centre profile. The intruder is left out.

        Parameters
        ----------
        z_mm : array_like, optional
            Heights [mm] in the truth z origin; default as :meth:`truth_profile`.

        Returns
        -------
        DataFrame with ``z_mm``, ``depth_mm``, ``u_m_s`` (NaN where no bead crosses the height) and
        ``chord_px`` (total chord length of the beads there, over the scene period) [px].
        """
        base = self.truth_profile(z_mm)
        y = self.origin_row - base["z_mm"].to_numpy() / self.params.mm_per_px
        r = self.bd / 2
        u = self.params.velocity_m_s((self.by - self.bed_row) * self.params.mm_per_px)
        ch = np.sqrt(np.clip(r[None, :] ** 2 - (y[:, None] - self.by[None, :]) ** 2, 0, None))
        total = ch.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            base["u_m_s"] = np.where(total > 0, (ch * u[None, :]).sum(axis=1) / total, np.nan)
        base["chord_px"] = total
        return base
