"""The repetitions of a campaign against the population and the intruder model.

A campaign folder is the output of ``python -m flume campaign``: ``runs/<name>/`` holds one run
directory per repetition, finished when its ``summary.json`` says ``"finished": true``.

Each repetition's rise ``trajectory.csv`` (the stats stage's display-step positions up to t_end) is
aligned at the end of its plateau (``plateau_end_s`` of ``summary.json``: the caging before the
rise, which no model here describes), or, as an option, at release (``t_start_s``, the first
tracked frame). Its elevation is the centre's height above its own bed line, -depth_mm. After a
repetition has reached the bed line its last elevation is held, as the population's grains stay
at the top of the bed; a repetition that did not reach it (the recording ended first) counts only
while it was tracked. The repetitions' mean and sample standard deviation are taken on a common
time grid (the finest display step).

The population starts from the repetitions' depths at that origin (one Gaussian each), and the
intruder model from their mean depth (as thesis IV.7.3 does), both on the flume bed averaged over
the repetitions (:func:`model.continuum.flume_bed.flume_bed`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from flume.rundir import read_json

__all__ = [
    "ALIGNMENTS",
    "Repetition",
    "finished_runs",
    "mean_curve",
    "read_repetition",
]

log = logging.getLogger(__name__)

#: origins of the repetitions' time axes
ALIGNMENTS = ("plateau-end", "release")


def finished_runs(campaign_dir: str | Path) -> list[Path]:
    """The finished run directories of a campaign folder, sorted by name.

    Raises
    ------
    FileNotFoundError
        No such folder, or no ``runs/`` folder in it (naming it).
    ValueError
        No finished repetition (naming ``runs/`` and what it holds).
    """
    root = Path(campaign_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: campaign folder not found")
    runs = root / "runs"
    if not runs.is_dir():
        raise FileNotFoundError(
            f"{runs}: not found; expected the output folder of `python -m flume campaign` (one run "
            "directory per repetition in runs/)"
        )
    dirs = sorted(p for p in runs.iterdir() if p.is_dir())
    done = [p for p in dirs if read_json(p / "summary.json", default={}).get("finished") is True]
    if not done:
        listed = ", ".join(p.name for p in dirs[:10]) or "no run directory"
        raise ValueError(
            f'{runs}: no finished repetition (a summary.json with "finished": true) among '
            f"{len(dirs)} run director{'y' if len(dirs) == 1 else 'ies'} ({listed}); run "
            f"`python -m flume campaign EXPERIMENTS --out {root}` to finish them"
        )
    return done


@dataclass(frozen=True)
class Repetition:
    """One repetition's rise, aligned.

    Attributes
    ----------
    name : str
    run_dir : Path
    t_s : ndarray
        Time since the alignment origin [s] (>= 0).
    elevation_mm : ndarray
        Centre's height above the bed line [mm] (negative in the bed).
    origin_s : float
        The origin in the run's own time [s].
    t_end_s : float
        t_end - origin [s].
    reached_bed_line : bool
    start_depth_mm : float
        Depth at the origin [mm].
    """

    name: str
    run_dir: Path
    t_s: np.ndarray
    elevation_mm: np.ndarray
    origin_s: float
    t_end_s: float
    reached_bed_line: bool
    start_depth_mm: float


def read_repetition(run_dir: str | Path, align: str = "plateau-end") -> Repetition:
    """A repetition's aligned rise from its run directory.

    Raises
    ------
    FileNotFoundError
        No ``trajectory.csv`` (naming it).
    ValueError
        An unknown alignment, a missing or null origin in ``summary.json`` (e.g. no plateau
        found), or a trajectory without ``t_s`` and ``depth_mm``, naming the file.
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align = {align!r}; expected one of {', '.join(ALIGNMENTS)}")
    run = Path(run_dir)
    path = run / "trajectory.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (written by the stats stage)")
    summary = read_json(run / "summary.json", default={})
    key = "plateau_end_s" if align == "plateau-end" else "t_start_s"
    origin = summary.get(key)
    if origin is None or not math.isfinite(float(origin)):
        raise ValueError(
            f"{run / 'summary.json'}: {key} is null (no {align.replace('-', ' ')} to align on"
            + (": no plateau found before the rise)" if align == "plateau-end" else ")")
        )
    df = pd.read_csv(path)
    if not {"t_s", "depth_mm"} <= set(df.columns):
        raise ValueError(f"{path}: expected columns t_s and depth_mm")
    df = df.dropna(subset=["t_s", "depth_mm"]).sort_values("t_s")
    t = df["t_s"].to_numpy(float) - float(origin)
    e = -df["depth_mm"].to_numpy(float)
    if t.size < 2 or t[-1] <= 0:
        raise ValueError(f"{path}: fewer than two positions after {key} = {origin} s")
    start = float(-np.interp(0.0, t, e))
    keep = t >= 0
    t_end = summary.get("t_end_s")
    t_end = float(t_end) - float(origin) if t_end is not None else float(t[-1])
    return Repetition(
        name=run.name,
        run_dir=run,
        t_s=np.concatenate([[0.0], t[keep & (t > 0)]]),
        elevation_mm=np.concatenate([[-start], e[keep & (t > 0)]]),
        origin_s=float(origin),
        t_end_s=t_end,
        reached_bed_line=bool(summary.get("reached_bed_line")),
        start_depth_mm=start,
    )


def mean_curve(reps: list[Repetition], t_s: np.ndarray | None = None) -> pd.DataFrame:
    """The repetitions' mean elevation and spread on a common time grid.

    Parameters
    ----------
    reps : list of Repetition
    t_s : ndarray, optional
        Times [s]; default from 0 to the latest end, at the finest median display step.

    Returns
    -------
    DataFrame
        ``t_s, elevation_mean_mm, elevation_std_mm`` (sample std, 0 for one repetition) and
        ``n_repetitions`` (how many count at that time, see the module docstring).
    """
    if not reps:
        raise ValueError("mean_curve: no repetition")
    if t_s is None:
        step = min(float(np.median(np.diff(r.t_s))) for r in reps)
        t_max = max(float(r.t_s[-1]) for r in reps)
        t_s = np.arange(0.0, t_max + 0.5 * step, step)
    t_s = np.asarray(t_s, dtype=float)
    rows = []
    for r in reps:
        e = np.interp(t_s, r.t_s, r.elevation_mm)
        if not r.reached_bed_line:
            e = np.where(t_s <= r.t_s[-1], e, np.nan)
        rows.append(e)
    a = np.vstack(rows)
    n = np.isfinite(a).sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.nansum(a, axis=0) / np.where(n > 0, n, 1)
        dev = np.where(np.isfinite(a), a - mean, 0.0)
        std = np.sqrt((dev**2).sum(axis=0) / np.where(n > 1, n - 1, 1))
    return pd.DataFrame(
        {
            "t_s": t_s,
            "elevation_mean_mm": np.where(n > 0, mean, np.nan),
            "elevation_std_mm": np.where(n > 1, std, np.where(n == 1, 0.0, np.nan)),
            "n_repetitions": n,
        }
    )
