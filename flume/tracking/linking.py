"""Linking detections into trajectories (trackpy) and picking the intruder among them.

Frame-to-frame association is trackpy's job (``trackpy.link``: KD-tree candidates within
``search_range``, subnetwork resolution, ``memory`` for short disappearances). With a stride of
``every`` frames the search range must cover the largest grain displacement over that stride; see
:func:`search_range_for`. Gaps stay gaps: a bead missing in a frame has no row there, never an
interpolated position.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pandas as pd

from flume.config import TrackSettings

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["link_detections", "search_range_for", "select_intruder"]

log = logging.getLogger(__name__)


def search_range_for(
    *,
    fps: float,
    mm_per_px: float,
    every: int,
    d_s_mm: float,
    max_speed_m_s: float | None = None,
) -> float:
    """Linking search range [px] for a frame stride.

    Parameters
    ----------
    fps : float
        Frame rate [frames/s].
    mm_per_px : float
        Image scale [mm/px].
    every : int
        Stride between linked frames [frames].
    d_s_mm : float
        Bed bead diameter [mm].
    max_speed_m_s : float, optional
        Largest grain speed in the field of view [m/s] (``vMax``). Without it, the recording is
        assumed to follow the design rule of the thesis (IV.5): the frame rate is chosen so that a
        grain moves less than one bed-bead diameter between successive frames.

    Returns
    -------
    float
        ``every`` times the largest displacement per frame [px], at least 1 px.
    """
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    if max_speed_m_s is not None:
        per_frame_px = max_speed_m_s * 1e3 / fps / mm_per_px
    else:
        per_frame_px = d_s_mm / mm_per_px
    return max(1.0, every * per_frame_px)


def link_detections(
    df: pd.DataFrame,
    *,
    search_range_px: float,
    memory: int = 0,
    predict: bool = True,
    adaptive_stop: float | None = None,
) -> pd.DataFrame:
    """Link per-frame detections into trajectories with trackpy.

    Parameters
    ----------
    df : DataFrame
        Detections with ``frame`` (int) and ``x_px``, ``y_px`` [px]; other columns are kept.
    search_range_px : float
        Largest displacement between two linked (consecutive in the table) frames [px].
    memory : int
        Number of linked frames a bead may be missing and keep its identity (trackpy ``memory``;
        with a stride, in strides).
    predict : bool
        Use trackpy's nearest-velocity predictor: the search starts from where the bead would be
        at its last velocity, which keeps dense, fast layers (saltating beads moving half a
        diameter per frame) unambiguous.
    adaptive_stop : float, optional
        Smallest search range [px] trackpy may shrink to when a subnetwork is too large (default
        ``search_range_px / 4``).

    Returns
    -------
    DataFrame
        A copy of ``df`` sorted by (frame, particle) with an integer ``particle`` column.
    """
    import trackpy

    missing = [c for c in ("frame", "x_px", "y_px") if c not in df]
    if missing:
        raise ValueError(f"detections lack column(s) {missing}; expected frame, x_px, y_px")
    if not math.isfinite(search_range_px) or search_range_px <= 0:
        raise ValueError(
            f"search_range_px = {search_range_px!r}; expected a positive distance in px"
        )
    out = df.reset_index(drop=True).copy()
    out["frame"] = out["frame"].astype(np.int64)
    if out.empty:
        out["particle"] = pd.Series(dtype=np.int64)
        return out
    # trackpy counts memory in consecutive 'frame' values: relabel a strided table 0, 1, 2, ...
    frames = np.sort(out["frame"].unique())
    step = np.gcd.reduce(np.diff(frames)) if len(frames) > 1 else 1
    step = int(step) if step > 0 else 1
    out["_t"] = ((out["frame"] - frames[0]) // step).astype(np.int64)
    kw = dict(
        memory=int(memory),
        pos_columns=["x_px", "y_px"],
        t_column="_t",
        adaptive_stop=adaptive_stop if adaptive_stop is not None else search_range_px / 4,
        adaptive_step=0.9,
    )
    trackpy.quiet()
    if predict:
        pred = trackpy.predict.NearestVelocityPredict()
        linked = pred.link_df(out, search_range_px, **kw)
    else:
        linked = trackpy.link(out, search_range_px, **kw)
    linked = linked.drop(columns="_t").sort_values(["frame", "particle"]).reset_index(drop=True)
    linked["particle"] = linked["particle"].astype(np.int64)
    return linked


def select_intruder(
    tracks: pd.DataFrame,
    diameter_px: float,
    *,
    size_tolerance: float = _TRACK.size_tolerance,
    max_jump_px: float | None = None,
) -> pd.DataFrame:
    """The intruder among linked tracks: the longest track of the right size, with the segments
    that continue it after a gap longer than the linking memory.

    Parameters
    ----------
    tracks : DataFrame
        Linked detections (``frame``, ``particle``, ``x_px``, ``y_px``, ``diameter_px``).
    diameter_px : float
        Intruder diameter [px]; tracks whose median fitted diameter differs by more than
        ``size_tolerance`` (relative) are other beads.
    max_jump_px : float, optional
        Largest distance [px] between the end of one segment and the start of the next for them to
        be chained (per frame of gap it is the distance per frame; default: no chaining).

    Returns
    -------
    DataFrame
        Rows of the intruder only, sorted by frame, ``particle`` set to the id of the main segment.
        Empty (same columns) if no track has the intruder's size.
    """
    if tracks.empty:
        return tracks.copy()
    size = tracks.groupby("particle")["diameter_px"].median()
    ok = size[(size - diameter_px).abs() <= size_tolerance * diameter_px].index
    cand = tracks[tracks["particle"].isin(ok)]
    if cand.empty:
        log.warning(
            "no track has the intruder diameter %.1f px (+-%.0f %%); track sizes: %s",
            diameter_px,
            100 * size_tolerance,
            ", ".join(f"{v:.1f}" for v in size.head(10)),
        )
        return tracks.iloc[0:0].copy()
    length = cand.groupby("particle").size().sort_values(ascending=False)
    main = int(length.index[0])
    if len(length) > 1 and length.iloc[1] > 0.5 * length.iloc[0] and max_jump_px is None:
        log.warning(
            "%d tracks of the intruder's size; the longest (%d detections) is taken as the "
            "intruder, the next has %d",
            len(length),
            length.iloc[0],
            length.iloc[1],
        )
    chosen = cand[cand["particle"] == main]
    if max_jump_px is not None:
        chosen = _chain(cand, chosen, max_jump_px)
    out = chosen.sort_values("frame").copy()
    out["particle"] = main
    return out.reset_index(drop=True)


def _chain(cand: pd.DataFrame, chosen: pd.DataFrame, max_jump_px: float) -> pd.DataFrame:
    """Greedily attach segments that start after the current end (or end before the current start)
    close enough to it, so an intruder lost for longer than the memory stays one trajectory."""
    used = {int(chosen["particle"].iloc[0])}
    segs = {int(p): g.sort_values("frame") for p, g in cand.groupby("particle")}
    changed = True
    while changed:
        changed = False
        f0, f1 = chosen["frame"].min(), chosen["frame"].max()
        first, last = chosen.loc[chosen["frame"].idxmin()], chosen.loc[chosen["frame"].idxmax()]
        best = None
        for p, g in segs.items():
            if p in used:
                continue
            if g["frame"].min() > f1:
                gap = g["frame"].min() - f1
                a, b = last, g.iloc[0]
            elif g["frame"].max() < f0:
                gap = f0 - g["frame"].max()
                a, b = g.iloc[-1], first
            else:
                continue
            dist = math.hypot(a["x_px"] - b["x_px"], a["y_px"] - b["y_px"])
            if dist <= max_jump_px * gap and (best is None or gap < best[0]):
                best = (gap, p)
        if best is not None:
            used.add(best[1])
            chosen = pd.concat([chosen, segs[best[1]]])
            changed = True
    return chosen
