"""Shared figure conventions: publication style and atomic PNG + PDF saving."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen on the lab servers and in CI

import matplotlib.pyplot as plt

__all__ = ["STYLE", "new_figure", "save_figure"]

#: rcParams for every figure of the toolkit (single-column journal width, readable fonts)
STYLE = {
    "figure.figsize": (6.0, 4.0),
    "figure.dpi": 100,
    "savefig.dpi": 200,
    "savefig.bbox": "tight",
    "font.size": 10,
    "axes.labelsize": 10,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.2,
    "image.cmap": "gray",
}


def new_figure(*args, **kwargs):
    """``plt.subplots`` under the toolkit's style."""
    with plt.rc_context(STYLE):
        return plt.subplots(*args, **kwargs)


def save_figure(
    fig,
    path_without_suffix: str | Path,
    formats: tuple[str, ...] = ("png", "pdf"),
    *,
    dpi: float | None = None,
    tight: bool = True,
) -> list[Path]:
    """Save ``fig`` as PNG and PDF next to each other, atomically, then close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path_without_suffix : str or Path
        e.g. ``RUN/figures/trajectory_z_t``; the suffixes are added.
    formats : tuple of str
        The formats written.
    dpi : float, optional
        Resolution of the raster formats [dots/inch] (default ``STYLE["savefig.dpi"]``).
    tight : bool
        Crop the margins to the drawn artists (``bbox_inches="tight"``: one more drawing pass
        per format); False keeps the figure's own layout, for a figure laid out by hand.

    Returns
    -------
    list of Path
        The files written.
    """
    base = Path(path_without_suffix)
    base.parent.mkdir(parents=True, exist_ok=True)
    written = []
    try:
        # savefig(bbox_inches=None) falls back on the rc value: "standard" is matplotlib's
        # "no tight box"
        with plt.rc_context(STYLE if tight else {**STYLE, "savefig.bbox": "standard"}):
            for fmt in formats:
                target = base.with_name(base.name + "." + fmt)
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{target.name}.", suffix=".part", dir=base.parent
                )
                os.close(fd)
                try:
                    fig.savefig(tmp, format=fmt, **({} if dpi is None else {"dpi": dpi}))
                    os.replace(tmp, target)
                except BaseException:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(tmp)
                    raise
                written.append(target)
    finally:
        plt.close(fig)
    return written
