"""The tracks of a recording, in one call: :func:`measure_tracks`, for the intruder and for every
opaque bead.

Mode ``intruder`` follows the single intruder with the window tracker of
:mod:`flume.tracking.intruder`; mode ``all`` detects every opaque bead in every frame
(:func:`flume.tracking.every_bead.detect_all`); both are linked with trackpy
(:mod:`flume.tracking.linking`) and given physical coordinates from the bed line. What the ``track``
stage writes and draws is carried by the :class:`TrackResult`.
"""

from __future__ import annotations

import logging
import math
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from flume.calibration import Calibration
from flume.config import Experiment
from flume.io import FrameSequence
from flume.tracking.candidates import DETECTION_COLUMNS
from flume.tracking.every_bead import detect_all, iter_detect_all, to_physical
from flume.tracking.intruder import track_intruder
from flume.tracking.linking import (
    link_detections,
    link_detections_iter,
    search_range_for,
    select_intruder,
)

__all__ = ["MODES", "TrackResult", "link_one_per_frame", "measure_tracks"]

log = logging.getLogger(__name__)

#: the tracking modes: one intruder (window tracker) or every opaque bead
MODES = ("intruder", "all")


class TableSink(Protocol):
    """Where streamed tracks go: any object with ``write(DataFrame)`` that appends the rows
    (:class:`flume.rundir.TableWriter` in the track stage)."""

    def write(self, df: pd.DataFrame) -> None: ...


@dataclass
class TrackResult:
    """What :func:`measure_tracks` returns.

    Attributes
    ----------
    tracks : DataFrame
        Every linked bead in the columns of ``tracks.csv`` (physical coordinates included).
    intruder : DataFrame
        The intruder alone, the columns of ``intruder.csv`` (``tracks`` plus ``depth_mm``).
    summary : dict
        The counts and status of the run (see :func:`measure_tracks`).
    sample_frames : dict
        A few frames (first, middle, last detected) for the overlay figures, by frame number.
    options : dict
        What the tracking used (mode, stride, search range, trackpy prediction, status,
        window searches), for ``settings.json``.
    messages : list of str
        Why the result is partial (already logged), empty when it is not.
    """

    tracks: pd.DataFrame
    intruder: pd.DataFrame
    summary: dict[str, Any]
    sample_frames: dict[int, np.ndarray]
    options: dict[str, Any]
    messages: list[str] = field(default_factory=list)

    @property
    def status(self) -> str:
        """``"ok"``, or ``"partial"`` when no intruder was found or it was lost before the end."""
        return self.summary["status"]


def measure_tracks(
    recording: FrameSequence,
    exp: Experiment,
    *,
    bed_row_px: float | None,
    mode: str | None = None,
    every: int | None = None,
    progress: bool = False,
    tracks_writer: TableSink | None = None,
) -> TrackResult:
    """Detect and link the opaque bead(s) of an open recording, in physical coordinates.

    Parameters
    ----------
    recording : FrameSequence
        The frames (:func:`flume.io.open_recording`, or :class:`flume.io.ArrayRecording`).
    exp : Experiment
        Scale, frame rate, bead sizes, ``[processing.track]``.
    bed_row_px : float or None
        Mean bed-line row [px, full frame] (``lines.json``), the origin of the depths.
    mode : {"intruder", "all"}, optional
        Default: ``exp.processing.track.mode``.
    every : int, optional
        Frame stride [frames]; default ``exp.processing.track.every``.
    progress : bool
        Show progress bars.
    tracks_writer : TableSink, optional
        Mode ``all`` only: detect and link frame by frame and append the linked tracks to this
        writer in chunks, so that memory does not grow with the number of frames; the result's
        ``tracks`` then holds only the rows of the overlay frames (the writer holds them all).

    Returns
    -------
    TrackResult
        ``summary``: ``status`` ("ok" or "partial"), ``message``, ``frames_searched``,
        ``frames_detected``, ``detected_fraction``, ``n_tracks``, ``intruder_frames``,
        ``intruder_unreliable``, ``sigma_px_median`` [px], ``diameter_px_nominal`` [px],
        ``searches``, ``mode``, ``every``, ``search_range_px`` [px], ``lost_at_frame``,
        ``lost_near_edge``.

    Raises
    ------
    ValueError
        For an unknown mode.
    """
    settings = exp.processing.track
    mode, every = resolve_mode(exp, mode, every)
    search_px = search_range_for(
        fps=exp.recording.fps,
        mm_per_px=exp.recording.mm_per_px,
        every=every,
        d_s_mm=exp.grains.d_s_mm,
        max_speed_m_s=settings.max_speed_m_s,
    )
    # search range for trackpy: one displacement bound per stride; in intruder mode the window
    # search already associates detections, and trackpy only splits the track at long gaps.
    predict = mode == "all" and search_px > 0.5 * exp.d_l_px
    if mode == "all" and tracks_writer is not None:
        tracks_out, intruder_out, counts, seen = _stream_all(
            recording, exp, every, search_px, predict, bed_row_px, tracks_writer, progress
        )
        searches = None
    else:
        det, seen = _detect(recording, exp, mode, every, search_px, progress)
        if mode == "intruder" and det["frame"].is_unique:
            tracks = link_one_per_frame(det, search_range_px=search_px, memory=settings.memory)
        else:
            tracks = link_detections(
                det, search_range_px=search_px, memory=settings.memory, predict=predict
            )
        intruder = select_intruder(tracks, exp.d_l_px, max_jump_px=search_px)
        tracks_out, intruder_out = _physical(exp, tracks, intruder, seen["full_width"], bed_row_px)
        counts = (
            int(det["frame"].nunique()) if len(det) else 0,
            int(tracks["particle"].nunique()) if len(tracks) else 0,
        )
        searches = det.attrs.get("searches")
    status, messages, lost_at, edge = _status(exp, intruder_out, every, seen)
    for m in messages:
        log.warning(m)
    summary = _summary(exp, counts, searches, intruder_out, seen, status=status, messages=messages)
    summary.update(
        mode=mode,
        every=every,
        search_range_px=search_px,
        lost_at_frame=lost_at,
        lost_near_edge=edge,
    )
    options = {
        "mode": mode,
        "every": every,
        "search_range_px": search_px,
        "predict": predict,
        "status": status,
        "searches": searches,
    }
    return TrackResult(tracks_out, intruder_out, summary, seen["sample_frames"], options, messages)


def link_one_per_frame(
    det: pd.DataFrame, *, search_range_px: float, memory: int = 0
) -> pd.DataFrame:
    """:func:`flume.tracking.linking.link_detections` (``predict=False``) for at most one
    detection per frame, as the intruder tracker gives: the same table, the same ids.

    Why by hand: trackpy's import costs about 0.6-1.3 s, a third of a short ``flume track``
    run, and with one detection per frame its linking (Crocker-Grier with ``memory``) reduces
    to a few lines: a detection joins the nearest track seen within the last ``memory + 1``
    strides closer than ``search_range_px`` (any other choice costs more in trackpy's sum of
    squared displacements, where an unlinked track costs ``search_range_px`` squared), else it
    starts a new track, numbered in order. ``tests/test_track.py`` checks it against trackpy.

    Parameters
    ----------
    det : DataFrame
        Detections with ``frame`` (each at most once), ``x_px``, ``y_px`` [px].
    search_range_px : float
        Largest displacement between two linked strides [px].
    memory : int
        Strides a track may miss and keep its identity.

    Returns
    -------
    DataFrame
        A copy of ``det`` sorted by frame with an integer ``particle`` column.
    """
    if not np.isfinite(search_range_px) or search_range_px <= 0:
        raise ValueError(
            f"search_range_px = {search_range_px!r}; expected a positive distance in px"
        )
    out = det.reset_index(drop=True).copy()
    out["frame"] = out["frame"].astype(np.int64)
    if not out["frame"].is_unique:
        raise ValueError("link_one_per_frame takes at most one detection per frame")
    out = out.sort_values("frame", kind="stable").reset_index(drop=True)
    frames = out["frame"].to_numpy()
    # strides as trackpy counts them (link_detections relabels a strided table 0, 1, 2, ...)
    step = int(np.gcd.reduce(np.diff(frames))) if len(frames) > 1 else 1
    t = (frames - (frames[0] if len(frames) else 0)) // max(step, 1)
    xs, ys = out["x_px"].to_numpy(float), out["y_px"].to_numpy(float)
    ids = np.empty(len(out), dtype=np.int64)
    alive: list[list] = []  # [id, last stride, x, y] of the tracks that may still continue
    n_tracks = 0
    for i in range(len(out)):
        alive = [a for a in alive if t[i] - a[1] - 1 <= memory]
        best, best_d = None, search_range_px
        for a in alive:
            d = math.hypot(xs[i] - a[2], ys[i] - a[3])
            if d < best_d:
                best, best_d = a, d
        if best is None:  # a new track, numbered in order of appearance like trackpy's
            best = [n_tracks, 0, 0.0, 0.0]
            n_tracks += 1
            alive.append(best)
        best[1:] = [t[i], xs[i], ys[i]]
        ids[i] = best[0]
    out["particle"] = ids
    return out


def resolve_mode(exp: Experiment, mode: str | None, every: int | None) -> tuple[str, int]:
    """The mode and stride to use: the given ones, else ``[processing.track]``'s."""
    settings = exp.processing.track
    mode = mode or settings.mode
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}; expected 'intruder' or 'all'")
    return mode, int(every or settings.every)


def _edge_of(x: float, y: float, shape, roi_offset, margin: float) -> str | None:
    """Which ROI edge (as the flow sees it) a position is within ``margin`` px of."""
    H, W = shape
    x -= roi_offset[0]
    y -= roi_offset[1]
    if x < margin:
        return "left"
    if x > W - 1 - margin:
        return "right"
    if y < margin:
        return "top"
    if y > H - 1 - margin:
        return "bottom"
    return None


def _detect(
    rec: FrameSequence, exp: Experiment, mode: str, every: int, search_px: float, progress: bool
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Stream the recording once: the detections, and what the rest of the measurement needs of
    the recording (frames searched, ROI shape and offset, full width, overlay frames)."""
    settings = exp.processing.track
    rec_set = exp.recording
    if mode == "intruder":
        # window growth per missed stride: the intruder moves at most one bed-bead diameter
        # per frame (the frame-rate design rule), so this bound covers any real motion
        det = track_intruder(
            rec,
            diameter_px=exp.d_l_px,
            settings=settings,
            every=every,
            step_px=search_px,
            fps=rec_set.fps,
            max_row=rec_set.bottom_row,
            progress=progress,
        )
    else:
        det = detect_all(
            rec,
            diameter_px=exp.d_l_px,
            every=every,
            max_row=rec_set.bottom_row,
            min_visible_fraction=settings.min_visible_fraction,
            progress=progress,
        )
    seen = {
        "frames_searched": int(det.attrs.get("frames_searched", 0)),
        "last_frame": det.attrs.get("last_frame"),
        "shape": rec.shape,
        "full_width": rec.frame_shape[1],
        "roi_offset": rec.roi_offset,
        "sample_frames": _sample_frames(det, rec),
    }
    return det, seen


def _stream_all(
    rec: FrameSequence,
    exp: Experiment,
    every: int,
    search_px: float,
    predict: bool,
    bed_row: float | None,
    writer: TableSink,
    progress: bool,
    chunk_frames: int = 50,
) -> tuple[pd.DataFrame, pd.DataFrame, tuple[int, int], dict[str, Any]]:
    """Mode ``all`` as a stream: detect, link and convert frame by frame, append the tracks to
    ``writer`` every ``chunk_frames`` frames. What is held besides the chunk: the rows of the
    overlay frames, the diameters of the tracks still open and one summary per finished track
    of the intruder's size (:class:`StreamedIntruder`; their rows wait on disk).

    Returns ``(overlay-frame tracks, intruder, (frames detected, tracks), seen)``."""
    settings = exp.processing.track
    D = exp.d_l_px
    idx = rec.indices(0, None, every)
    mid_target = idx[len(idx) // 2] if len(idx) else 0
    stream = link_detections_iter(
        iter_detect_all(
            rec,
            diameter_px=D,
            every=every,
            max_row=exp.recording.bottom_row,
            min_visible_fraction=settings.min_visible_fraction,
            progress=progress,
        ),
        search_range_px=search_px,
        frame_step=every,
        memory=settings.memory,
        predict=predict,
    )
    # a detection far from the intruder's size cannot move its track's median into the
    # tolerance of select_intruder, so twice the tolerance keeps every row it could choose
    near = 2.0 * settings.size_tolerance * D
    cal = _calibration(exp, rec.frame_shape[1], bed_row)
    first = mid = last = None  # (frame, physical rows) for the overlays
    picker = StreamedIntruder(D, settings.size_tolerance, (settings.memory + 2) * every)
    cand: list[pd.DataFrame] = []
    buf: list[pd.DataFrame] = []
    n_frames = 0
    top_id, n_tracks = -1, 0
    for df in stream:
        n_frames += 1
        # trackpy numbers new tracks in increasing order: ids above the largest seen are new
        ids = df["particle"].to_numpy()
        n_tracks += int(np.count_nonzero(ids > top_id))
        top_id = max(top_id, int(ids.max()))
        cand.append(df[(df["diameter_px"] - D).abs() <= near])
        phys = _tracks_columns(to_physical(df, cal))
        f = int(df["frame"].iloc[0])
        first = first or (f, phys)
        if mid is None or abs(f - mid_target) < abs(mid[0] - mid_target):
            mid = (f, phys)
        last = (f, phys)
        buf.append(phys)
        if len(buf) >= chunk_frames:
            writer.write(pd.concat(buf, ignore_index=True))
            picker.add(pd.concat(cand, ignore_index=True))
            buf, cand = [], []
    if buf:
        writer.write(pd.concat(buf, ignore_index=True))
    if cand:
        picker.add(pd.concat(cand, ignore_index=True))
    intruder = picker.select(max_jump_px=search_px)
    intruder_out = _score_dropped(to_physical(intruder, cal if len(intruder) else None))
    samples = dict(s for s in (first, mid, last) if s is not None)
    overlay = (
        pd.concat(list(samples.values()), ignore_index=True)
        if samples
        else _tracks_columns(to_physical(intruder, None))
    )
    seen = {
        "frames_searched": len(idx),
        "last_frame": None,
        "shape": rec.shape,
        "full_width": rec.frame_shape[1],
        "roi_offset": rec.roi_offset,
        "sample_frames": _read_frames(rec, sorted(samples) or [0]),
    }
    return overlay, intruder_out, (n_frames, n_tracks), seen


class StreamedIntruder:
    """:func:`flume.tracking.linking.select_intruder` on a stream of linked rows, with memory
    bounded by the open tracks, not by the recording.

    ``select_intruder`` needs, of each track, its median diameter, its length, its first and
    last rows, and the rows of the tracks it chooses. Here a track's diameters are held while
    it is open (seen within the last ``close_after`` frames: trackpy cannot continue it after
    its memory), then it is reduced to that summary, kept only when its median is of the
    intruder's size; the rows themselves go to temporary files, chunk by chunk, and only the
    chosen tracks' rows are read back. The choice (longest track of the size, then the
    segments chained greedily by the smallest gap) is ``select_intruder``'s, step for step, so
    the result is its result (``tests/test_track.py`` compares the two).

    Parameters
    ----------
    diameter_px : float
        Intruder diameter [px].
    size_tolerance : float
        Relative tolerance on a track's median diameter.
    close_after : int
        Frames after its last row after which a track cannot continue [frames].
    """

    def __init__(self, diameter_px: float, size_tolerance: float, close_after: int) -> None:
        import tempfile

        self.D, self.tol, self.close_after = diameter_px, size_tolerance, close_after
        self._dir = tempfile.TemporaryDirectory(prefix="flume_intruder_")
        self._chunks: list[Path] = []
        self._open: dict[int, list] = {}  # id -> [diameters, n, first (f, x, y), last (f, x, y)]
        # finished tracks of the right size, one entry each in parallel arrays (72 bytes a
        # track): id, length, first and last row (frame, x, y)
        self._ids = array("q")
        self._done = {k: array("d") for k in ("n", "f0", "x0", "y0", "f1", "x1", "y1")}
        self._columns: list[str] | None = None

    def add(self, rows: pd.DataFrame) -> None:
        """Linked rows (``frame``, ``particle``, ``x_px``, ``y_px``, ``diameter_px``, ...) of
        the next frames, in frame order."""
        if rows.empty:
            return
        self._columns = list(rows.columns)
        path = Path(self._dir.name) / f"chunk_{len(self._chunks):06d}.pkl"
        rows.to_pickle(path)
        self._chunks.append(path)
        fr = rows["frame"].to_numpy()
        pid = rows["particle"].to_numpy()
        xs, ys = rows["x_px"].to_numpy(), rows["y_px"].to_numpy()
        ds = rows["diameter_px"].to_numpy()
        for k in range(len(rows)):
            t = self._open.get(int(pid[k]))
            row = (int(fr[k]), float(xs[k]), float(ys[k]))
            if t is None:
                self._open[int(pid[k])] = [array("d", [ds[k]]), 1, row, row]
            else:
                t[0].append(ds[k])
                t[1] += 1
                t[3] = row
        self._close(int(fr[-1]) - self.close_after)

    def _close(self, before: float) -> None:
        """Reduce the tracks last seen before frame ``before`` to their summaries."""
        for p in [p for p, t in self._open.items() if t[3][0] < before]:
            d, n, first, last = self._open.pop(p)
            med = float(np.median(np.frombuffer(d)))
            if abs(med - self.D) <= self.tol * self.D:
                self._ids.append(p)
                for key, v in zip(self._done, (n, *first, *last)):
                    self._done[key].append(v)

    def select(self, *, max_jump_px: float | None) -> pd.DataFrame:
        """The intruder's rows, as ``select_intruder(all rows, D, max_jump_px=...)``."""
        self._close(float("inf"))
        try:
            return self._select(max_jump_px)
        finally:
            self._dir.cleanup()

    def _select(self, max_jump_px: float | None) -> pd.DataFrame:
        columns = self._columns or ["frame", *DETECTION_COLUMNS, "particle"]
        if not len(self._ids):
            if self._columns is not None:
                log.warning(
                    "no track has the intruder diameter %.1f px (+-%.0f %%)",
                    self.D,
                    100 * self.tol,
                )
            return pd.DataFrame(columns=columns)
        order = np.argsort(np.frombuffer(self._ids, dtype=np.int64), kind="stable")
        ids = np.frombuffer(self._ids, dtype=np.int64)[order]  # select_intruder's groupby order
        t = {k: np.frombuffer(v)[order] for k, v in self._done.items()}
        length = pd.Series(t["n"].astype(np.int64), index=ids)
        main = int(length.sort_values(ascending=False).index[0])
        used = [main]
        if max_jump_px is not None:
            # linking._chain on the summaries: the segment that starts after the chosen end
            # (or ends before its start) within max_jump_px per frame of gap, the smallest gap
            # first (the first in id order among equal gaps), until none is left
            free = ids != main
            m = int(np.flatnonzero(ids == main)[0])
            first = (t["f0"][m], t["x0"][m], t["y0"][m])
            last = (t["f1"][m], t["x1"][m], t["y1"][m])
            while free.any():
                after = free & (t["f0"] > last[0])
                before = free & ~after & (t["f1"] < first[0])
                gap = np.where(after, t["f0"] - last[0], first[0] - t["f1"])
                dist = np.where(
                    after,
                    np.hypot(last[1] - t["x0"], last[2] - t["y0"]),
                    np.hypot(t["x1"] - first[1], t["y1"] - first[2]),
                )
                ok = (after | before) & (dist <= max_jump_px * gap)
                if not ok.any():
                    break
                j = int(np.flatnonzero(ok)[np.argmin(gap[ok])])
                used.append(int(ids[j]))
                free[j] = False
                if after[j]:
                    last = (t["f1"][j], t["x1"][j], t["y1"][j])
                else:
                    first = (t["f0"][j], t["x0"][j], t["y0"][j])
        keep = set(used)
        parts = []
        for path in self._chunks:
            rows = pd.read_pickle(path)
            parts.append(rows[rows["particle"].isin(keep)])
        out = pd.concat(parts).sort_values("frame").copy()
        out["particle"] = main
        return out.reset_index(drop=True)


def _calibration(exp: Experiment, full_width: int, bed_row: float | None) -> Calibration | None:
    """The frame's calibration, or None (then the physical columns are NaN, with a warning)."""
    try:
        return Calibration.from_experiment(exp, frame_width_px=full_width, bed_row_px=bed_row)
    except ValueError as exc:
        log.warning("%s; z_mm is left NaN", exc)
        return None


def _score_dropped(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in ("score",) if c in df])


def _tracks_columns(df: pd.DataFrame) -> pd.DataFrame:
    """The columns of ``tracks.csv``: the physical table without ``depth_mm`` and ``score``."""
    return _score_dropped(df.drop(columns="depth_mm"))


def _physical(
    exp: Experiment,
    tracks: pd.DataFrame,
    intruder: pd.DataFrame,
    full_width: int,
    bed_row: float | None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``tracks`` and ``intruder`` in the output columns, with the physical coordinates."""
    cal = _calibration(exp, full_width, bed_row)
    return _tracks_columns(to_physical(tracks, cal)), _score_dropped(to_physical(intruder, cal))


def _status(
    exp: Experiment, intruder_out: pd.DataFrame, every: int, seen: dict
) -> tuple[str, list[str], int | None, str | None]:
    """A partial result is written but clearly marked: no intruder at all, or lost before the
    end (near which ROI edge, if any). Returns ``(status, messages, lost_at, edge)``."""
    D = exp.d_l_px
    if intruder_out.empty:
        return (
            "partial",
            [
                f"no opaque bead of diameter {D:.1f} px (d_l = {exp.grains.d_l_mm} mm) was found "
                f"in the {seen['frames_searched']} frames searched of {exp.source_path}"
            ],
            None,
            None,
        )
    last = intruder_out.iloc[-1]
    last_searched = seen["last_frame"]
    memory = exp.processing.track.memory
    if last_searched is None or int(last["frame"]) >= int(last_searched) - every * memory:
        return "ok", [], None, None
    lost_at = int(last["frame"])
    edge = _edge_of(last["x_px"], last["y_px"], seen["shape"], seen["roi_offset"], 0.75 * D)
    where = (
        f"near the {edge} edge of the ROI (it left the field of view)"
        if edge
        else "inside the ROI (hidden or not recognised)"
    )
    msg = (
        f"intruder lost after frame {lost_at} (t = {lost_at / exp.recording.fps:.2f} s), "
        f"{where}; the trajectory stops there, nothing after it is invented"
    )
    return "partial", [msg], lost_at, edge


def _summary(
    exp: Experiment,
    counts: tuple[int, int],
    searches: Any,
    intruder_out: pd.DataFrame,
    seen: dict,
    *,
    status: str,
    messages: list[str],
) -> dict[str, Any]:
    """The counts of the stage's returned summary (see :func:`run`); ``counts`` is
    ``(frames with a detection, tracks)``."""
    n = len(intruder_out)
    n_det, n_tracks = counts
    searched = seen["frames_searched"]
    return {
        "status": status,
        "message": "; ".join(messages) if messages else "intruder tracked",
        "frames_searched": searched,
        "frames_detected": n_det,
        "detected_fraction": n_det / searched if searched else 0.0,
        "n_tracks": n_tracks,
        "intruder_frames": n,
        "intruder_unreliable": int((~intruder_out["reliable"]).sum()) if n else 0,
        "sigma_px_median": float(intruder_out["sigma_px"].median()) if n else None,
        "diameter_px_nominal": exp.d_l_px,
        "searches": searches,
    }


def _sample_frames(det: pd.DataFrame, rec, n: int = 3) -> dict[int, np.ndarray]:
    """A few frames (first, middle, last detected) kept for the overlay figures."""
    frames = np.sort(det["frame"].unique()) if len(det) else np.array([0])
    pick = sorted({int(frames[0]), int(frames[len(frames) // 2]), int(frames[-1])})[:n]
    return _read_frames(rec, pick)


def _read_frames(rec, pick) -> dict[int, np.ndarray]:
    """The frames ``pick`` of ``rec``, leaving out (with a warning) any that cannot be read."""
    out = {}
    for f in pick:
        try:
            out[f] = rec[f]
        except (IndexError, OSError) as exc:  # an overlay is not worth failing the stage
            log.warning("overlay frame %d unreadable: %s", f, exc)
    return out
