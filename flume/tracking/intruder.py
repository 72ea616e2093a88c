"""The window tracker of the single opaque intruder: bounded cost per frame, every level from the images.

One opaque bead of known diameter D (``d_l_mm / mm_per_px``) is followed through a recording:

1. **Acquisition** (:meth:`IntruderTracker.acquire`): the grey levels of the frame
   (:func:`flume.tracking.candidates.estimate_levels`: the darkest patch of half a bead is the opaque
   level, a high percentile the backlight); a frame whose darkest patch transmits more than
   ``max_transmission`` of the backlight holds no opaque bead. Candidates are the cores of
   opaque discs of the known size (:func:`flume.tracking.candidates.find_disc_cores`: a matched filter of
   the disc's core on the pixels at the opaque level), not the distance map of everything darker
   than the frame's midpoint, which in a dense bed (30-60 % of the backlight) is the whole bed.
   Each candidate is refined (:func:`flume.tracking.refine.refine_bead`); the best-seen one is kept.
2. **Following**, frame by frame: the circle fit is first started at the constant-velocity
   prediction itself (one sampling pass when it is within ``converge_px``); it is kept when it
   is reliable, of the nominal size, mostly visible and close to the prediction.
3. **Window search** otherwise: the disc-core filter on a window around the prediction of half
   size ``search_window_d`` D plus the largest displacement since the last reliable position
   (``step_px`` per stride), doubled up to ``widen_steps`` times while nothing is found, so a
   failed search costs a few windows, not a full frame.
4. **Lost**: after ``memory`` strides without a position, the whole frame is searched again,
   at most every ``reacquire_s`` of recording, so a lost or absent bead costs little and is never
   replaced by a guess.

Only well-fitted positions feed the prediction (an edge seen on a third of the perimeter at
least, not one-sided, of the expected radius): a fit on a short arc (a bead mostly hidden behind
transparent beads in front of it) is reported, flagged, but does not steer the search. OpenCV runs
single-threaded during the loop: on these tiny arrays its worker pool only burns the core the
read-ahead thread of ``Recording.iter_frames`` needs.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from flume._opencv import single_threaded
from flume.config import TrackSettings
from flume.tracking.candidates import DETECTION_COLUMNS, Levels, estimate_levels, find_disc_cores
from flume.tracking.refine import RayGeometry, refine_bead
from flume.tracking.refine_batch import refine_beads_batch

if TYPE_CHECKING:
    from flume.io import FrameSequence

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["IntruderTracker", "TrackerLimits", "progress_bar", "track_intruder"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackerLimits:
    """The tracker's settings in pixels and strides, derived from ``[processing.track]``, the
    intruder diameter and the frame rate.

    Attributes
    ----------
    diameter_px : float
        Nominal intruder diameter D [px].
    window_half_px : float
        Half size of the first search window [px] (``search_window_d`` D).
    step_px : float
        Largest displacement per stride [px]; the window grows by it per stride without a
        reliable position.
    widen_steps : int
        Doublings of the window after a failed search before the frame is searched whole.
    memory : int
        Strides without a position after which the whole frame is searched again.
    reacquire_every : int
        While lost, search the whole frame only every this many strides.
    converge_px, fast_max_shift_px : float
        Fast path: second sampling pass threshold and largest distance to the prediction [px].
    min_visible_fraction, max_transmission, size_tolerance : float
        As in :class:`flume.config.TrackSettings`.
    max_row : float or None
        Largest admissible centre row [px] of the array tracked (the flume bottom).
    """

    diameter_px: float
    window_half_px: float
    step_px: float
    widen_steps: int = _TRACK.widen_steps
    memory: int = _TRACK.memory
    reacquire_every: int = 1
    converge_px: float = _TRACK.converge_px
    fast_max_shift_px: float = 0.0
    min_visible_fraction: float = _TRACK.min_visible_fraction
    max_transmission: float = _TRACK.max_transmission
    size_tolerance: float = _TRACK.size_tolerance
    max_row: float | None = None

    @classmethod
    def from_settings(
        cls,
        settings: TrackSettings,
        *,
        diameter_px: float,
        step_px: float,
        fps: float | None = None,
        every: int = _TRACK.every,
        max_row: float | None = None,
    ) -> TrackerLimits:
        """Limits for a recording: ``fps`` [frames/s] turns ``reacquire_s`` into strides
        (None: search the whole frame at every stride while lost)."""
        reacq = 1 if fps is None else max(1, round(settings.reacquire_s * fps / every))
        return cls(
            diameter_px=float(diameter_px),
            window_half_px=settings.search_window_d * diameter_px,
            step_px=float(step_px),
            widen_steps=settings.widen_steps,
            memory=settings.memory,
            reacquire_every=reacq,
            converge_px=settings.converge_px,
            fast_max_shift_px=settings.fast_max_shift_d * diameter_px,
            min_visible_fraction=settings.min_visible_fraction,
            max_transmission=settings.max_transmission,
            size_tolerance=settings.size_tolerance,
            max_row=max_row,
        )


class IntruderTracker:
    """Streaming state of the intruder search: grey levels, last reliable positions, apparent
    radius. :meth:`step` takes one frame and returns the detection (a dict of
    :data:`flume.tracking.candidates.DETECTION_COLUMNS` and fit diagnostics) or None."""

    def __init__(self, limits: TrackerLimits) -> None:
        self.lim = limits
        self.R0 = 0.5 * limits.diameter_px
        self.rays = RayGeometry.for_radius(self.R0)
        # crop covering every ray sample of a fit started at the prediction
        self.crop_half = math.ceil(float(self.rays.radii[-1])) + 2
        self.levels: Levels | None = None
        self.history: deque = deque(maxlen=2)  # (stride, x, y) of the last well-fitted positions
        # the last few, for the batched fast path's extrapolation over a batch (step_batch)
        self.recent: deque = deque(maxlen=6)
        self.radii: deque = deque(maxlen=50)
        self._r_app: float | None = None
        self._n_radii = 0
        self.lost_for: int | None = None  # strides since the last position; None: never seen
        self.t = -1
        self.counts = {"fast": 0, "window": 0, "full": 0}

    # ------------------------------------------------------------------ state
    @property
    def r_app(self) -> float:
        """Apparent radius [px]: median of the last well-seen fits (cached: read every frame,
        refreshed every 10 fits)."""
        if self._r_app is None:
            self._r_app = float(np.median(self.radii)) if len(self.radii) >= 5 else self.R0
        return self._r_app

    def _prior_sigma(self) -> float:
        return 0.03 if len(self.radii) >= 5 else 0.1

    def prediction(self, t: int) -> tuple[float, float, int]:
        """Constant-velocity prediction for stride ``t`` and the strides since the last
        well-fitted position."""
        t1, x1, y1 = self.history[-1]
        gap = t - t1
        if len(self.history) == 2 and self.history[0][0] == t1 - 1:
            _t0, x0, y0 = self.history[0]
            return x1 + (x1 - x0) * gap, y1 + (y1 - y0) * gap, gap
        return x1, y1, gap

    # ------------------------------------------------------------------ one frame
    def step(self, frame: np.ndarray) -> dict | None:
        """Process the next (strided) frame; returns the detection or None."""
        self.t += 1
        lim = self.lim
        res = None
        if self.history and self.lost_for is not None and self.lost_for <= lim.memory:
            res = self._follow(frame)
        elif self.lost_for is None or (self.lost_for - lim.memory) % lim.reacquire_every == 0:
            res = self.acquire(frame)
            if res is not None:
                self.history.clear()  # a re-acquisition: no velocity across the gap
                self.recent.clear()
        res = self._accept(res, frame.shape)
        if res is None:
            if self.lost_for is not None:
                self.lost_for += 1
            return None
        self.lost_for = 0
        return res

    def step_batch(self, frames: list[np.ndarray]) -> list[dict | None]:
        """:meth:`step` on several consecutive (strided) frames, the fast path fitted on all of
        them in one batch (:func:`flume.tracking.refine_batch.refine_beads_batch`).

        While the bead is followed frame by frame, the fits at the predictions of the next
        frames depend on each other only through the prediction, and the bead moves well under
        its radius per frame: the frames are fitted together, started on the straight line
        through the last positions. Each fit is then taken in turn where :meth:`step` would take
        its fast path: the start of its last pass within ``max_start_px`` of :meth:`prediction`
        (updated by the frames before it), reliable, mostly visible, within
        ``fast_max_shift_px`` of the prediction, of the nominal size. A frame whose fit does not
        pass goes through :meth:`step` itself (window search, re-acquisition, as ever). Returns
        one detection or None per frame, as :meth:`step` would.
        """
        fits = self._batch_fits(frames) if len(frames) > 1 else None
        out: list[dict | None] = []
        for j, frame in enumerate(frames):
            res = None if fits is None else self._take(fits, j, frame.shape)
            out.append(res if res is not None else self.step(frame))
        return out

    #: largest distance [px] between the start of a batched fit's last pass and the frame's own
    #: prediction: a fit started this close gives the same centre within its scatter (a pass
    #: that moves the centre by more than ``converge_px`` is followed by a second one, started
    #: at its centre, as frame by frame)
    max_start_px = 1.0

    def _batch_fits(self, frames: list[np.ndarray]) -> list | None:
        """Fits of the fast path on ``frames`` in one batch (:func:`refine_beads_batch`: per
        frame a detection in frame coordinates, or None where the batch cannot stand for
        :func:`refine_bead`), or None when the bead is not being followed frame by frame."""
        lim = self.lim
        if not (self.lost_for == 0 and self.levels is not None and len(self.history) == 2):
            return None
        (t0, x0, y0), (t1, x1, y1) = self.history
        if t0 != t1 - 1 or t1 != self.t:
            return None
        B = len(frames)
        k = np.arange(1, B + 1)
        rec = np.array(self.recent, dtype=float)
        if len(rec) == self.recent.maxlen and rec[-1, 0] - rec[0, 0] == len(rec) - 1:
            # a straight line through the last 6 positions: the two-point velocity of
            # prediction() scatters by ~0.04 px per frame, which over 16 frames would put most
            # starts beyond converge_px and cost a second pass (a parabola through the last 10
            # scatters more: measured, not taken); the path's curvature still moves the last
            # starts of a batch by up to ~1 px, a jolt by several (a second pass then)
            tt = rec[:, 0] - rec[:, 0].mean()
            vx = float(tt @ rec[:, 1]) / float(tt @ tt)
            vy = float(tt @ rec[:, 2]) / float(tt @ tt)
            xs = rec[:, 1].mean() + vx * (tt[-1] + k)
            ys = rec[:, 2].mean() + vy * (tt[-1] + k)
        else:
            xs = x1 + (x1 - x0) * k
            ys = y1 + (y1 - y0) * k
        return refine_beads_batch(
            frames,
            xs,
            ys,
            rays=self.rays,
            levels=self.levels,
            radius_prior_px=self.r_app,
            radius_prior_sigma=self._prior_sigma(),
            min_visible_fraction=lim.min_visible_fraction,
            max_transmission=lim.max_transmission,
            converge_px=lim.converge_px,
        )

    def _take(self, fits: list, j: int, shape: tuple[int, int]) -> dict | None:
        """Frame ``j`` of a batch (:meth:`_batch_fits`) as the fast path of :meth:`step`: the
        detection with the state updated, or None (nothing changed) where :meth:`step` must
        run."""
        lim = self.lim
        if j >= len(fits) or fits[j] is None or not self.history or self.lost_for != 0:
            return None
        px, py, gap = self.prediction(self.t + 1)
        res = dict(fits[j])
        if gap != 1 or math.hypot(res["start_x"] - px, res["start_y"] - py) > self.max_start_px:
            return None
        # the checks of fit_at, then those of _accept: a fit failing any of them is left to
        # step, which redoes it and goes on to the window search
        if math.hypot(res["x_px"] - px, res["y_px"] - py) > lim.fast_max_shift_px:
            return None
        if not res["reliable"] or res["visible_fraction"] < lim.min_visible_fraction:
            return None
        if abs(res["diameter_px"] - lim.diameter_px) > lim.size_tolerance * lim.diameter_px:
            return None
        if lim.max_row is not None and res["y_px"] > lim.max_row:
            return None
        res["score"] = res["visible_fraction"]
        self.t += 1
        self.counts["fast"] += 1
        return self._accept(res, shape)

    def _follow(self, frame: np.ndarray) -> dict | None:
        px, py, gap = self.prediction(self.t)
        fallback = None
        if gap == 1:
            res, fallback = self.fit_at(frame, px, py)
            if res is not None:
                self.counts["fast"] += 1
                return res
        res = self.window_search(frame, px, py, gap)
        if res is not None:
            self.counts["window"] += 1
            return res
        # beads in front of the intruder can defeat the window's core filter while the ray fit
        # at the prediction still finds the visible arc: kept, flagged, rather than a gap
        return fallback

    def acquire(self, frame: np.ndarray) -> dict | None:
        """Search the whole frame: levels, disc cores, refinement; the best-seen bead."""
        self.counts["full"] += 1
        levels = estimate_levels(frame, diameter_px=self.lim.diameter_px)
        if levels.transmission > self.lim.max_transmission:
            return None
        self.levels = levels
        H, W = frame.shape
        res = self._search(frame, 0, 0, W, H, max_cores=5)
        # a first sighting must rest on a sound edge geometry: a fit on a short arc anywhere in
        # the frame may be a dark patch of the bed, and would steer the search there (a bead
        # partly hidden behind front beads, but well fitted, is kept, flagged)
        return res if res is not None and res["well_fitted"] else None

    def window_search(self, frame: np.ndarray, px: float, py: float, gap: int) -> dict | None:
        """Disc-core search in windows around (px, py) doubling up to ``widen_steps`` times."""
        H, W = frame.shape
        half = self.lim.window_half_px + gap * self.lim.step_px
        for _ in range(self.lim.widen_steps + 1):
            xa, xb = max(0, int(px - half)), min(W, int(px + half) + 1)
            ya, yb = max(0, int(py - half)), min(H, int(py + half) + 1)
            res = self._search(frame, xa, ya, xb, yb, max_cores=1)
            if res is not None or (xa == 0 and ya == 0 and xb == W and yb == H):
                return res
            half *= 2
        return None

    def _search(self, frame, xa: int, ya: int, xb: int, yb: int, max_cores: int) -> dict | None:
        assert self.levels is not None
        if self.lim.max_row is not None:
            # no bead centre lies in the flume bottom (dark, wide): its rows are not searched
            yb = min(yb, math.floor(self.lim.max_row) + 1)
        if xb - xa < 3 or yb - ya < 3:
            return None
        thr = self.levels.opaque_threshold(self.lim.max_transmission)
        cores = find_disc_cores(
            frame[ya:yb, xa:xb], radius_px=self.r_app, threshold=thr, max_cores=max_cores
        )
        best = None
        for cy, cx, share in cores:
            res = self._refine_crop(frame, xa + cx, ya + cy, iterations=2, converge_px=0.0)
            if res is None:
                continue
            res["score"] = share
            key = (res["reliable"], res["visible_fraction"])
            if best is None or key > (best["reliable"], best["visible_fraction"]):
                best = res
        return best

    def fit_at(self, frame: np.ndarray, px: float, py: float) -> tuple[dict | None, dict | None]:
        """Ray fit started at the prediction itself: ``(result, None)`` when it passes the quality
        check, else ``(None, fallback)``, the fallback being the same fit flagged unreliable
        when it is at least an opaque disc near the prediction (None otherwise).

        While the bead is followed frame by frame the prediction lies within a fraction of a
        pixel of the centre, so the window search (which only provides a start within R/2) can
        be skipped: the fit is kept when it is reliable, of the nominal size, shows at least
        ``min_visible_fraction`` of the disc and lies within ``fast_max_shift_px`` of the
        prediction.
        """
        res = self._refine_crop(frame, px, py, iterations=2, converge_px=self.lim.converge_px)
        if res is None:
            return None, None
        if math.hypot(res["x_px"] - px, res["y_px"] - py) > self.lim.fast_max_shift_px:
            return None, None
        res["score"] = res["visible_fraction"]  # a fully seen free disc scores ~1
        if not res["reliable"] or res["visible_fraction"] < self.lim.min_visible_fraction:
            return None, {**res, "reliable": False}
        return res, None

    def _refine_crop(
        self, frame: np.ndarray, x: float, y: float, *, iterations: int, converge_px: float
    ) -> dict | None:
        """:func:`refine_bead` on a float crop around (x, y), in frame coordinates."""
        H, W = frame.shape
        m = self.crop_half
        xi, yi = round(x), round(y)
        sa, sb = max(0, xi - m), min(W, xi + m + 1)
        ra, rb = max(0, yi - m), min(H, yi + m + 1)
        if sb - sa < 3 or rb - ra < 3:
            return None
        sub = frame[ra:rb, sa:sb].astype(np.float32)
        res = refine_bead(
            sub,
            x - sa,
            y - ra,
            rays=self.rays,
            levels=self.levels,
            radius_prior_px=self.r_app,
            radius_prior_sigma=self._prior_sigma(),
            min_visible_fraction=self.lim.min_visible_fraction,
            max_transmission=self.lim.max_transmission,
            iterations=iterations,
            converge_px=converge_px,
        )
        if res is None or res["interior_transmission"] > self.lim.max_transmission:
            return None
        res["x_px"] += sa
        res["y_px"] += ra
        # the refinement's in-frame test used the crop; redo it against the frame
        if not (-0.5 <= res["x_px"] <= W - 0.5 and -0.5 <= res["y_px"] <= H - 0.5):
            return None
        if res["reliable"] and not (0 <= res["x_px"] < W and 0 <= res["y_px"] < H):
            res["reliable"] = False
        return res

    def _accept(self, res: dict | None, shape: tuple[int, int]) -> dict | None:
        lim = self.lim
        if res is None:
            return None
        if abs(res["diameter_px"] - lim.diameter_px) > lim.size_tolerance * lim.diameter_px:
            return None
        if res["visible_fraction"] < 0.5 * lim.min_visible_fraction:
            return None
        if lim.max_row is not None and res["y_px"] > lim.max_row:
            return None
        if res["well_fitted"]:
            self.history.append((self.t, res["x_px"], res["y_px"]))
            self.recent.append((self.t, res["x_px"], res["y_px"]))
            if res["reliable"] and res["arc_fraction"] > 0.5:
                self.radii.append(0.5 * res["diameter_px"])
                # the median of the last 50 moves slowly: refreshed every 10 fits, not per frame
                self._n_radii += 1
                if self._n_radii <= 5 or self._n_radii % 10 == 0:
                    self._r_app = None
        return res


def track_intruder(
    recording: FrameSequence,
    *,
    diameter_px: float,
    settings: TrackSettings | None = None,
    every: int = _TRACK.every,
    start: int = 0,
    stop: int | None = None,
    step_px: float | None = None,
    fps: float | None = None,
    max_row: float | None = None,
    progress: bool = True,
    batch: int = 16,
) -> pd.DataFrame:
    """Detections of the single opaque intruder in every ``every``-th frame of a recording.

    Parameters
    ----------
    recording : flume.io.Recording or flume.io.ArrayRecording
        Frames (cropped to the ROI; ``roi_offset`` is added back to the coordinates).
    diameter_px : float
        Intruder diameter d_l [px].
    settings : flume.config.TrackSettings, optional
        ``[processing.track]`` (defaults when omitted).
    every : int
        Frame stride [frames].
    start, stop : int
        Frame range (``stop`` exclusive; None: to the end).
    step_px : float, optional
        Largest displacement per stride [px] (default ``diameter_px / 4``; the stage passes the
        linking search range, one bed-bead diameter per frame).
    fps : float, optional
        Frame rate [frames/s], for ``reacquire_s`` (None: search the frame whole at every stride
        while lost).
    max_row : float, optional
        Largest admissible centre row of the full frame [px] (the flume bottom row).
    progress : bool
        Show a tqdm progress bar.
    batch : int
        Frames fitted together on the fast path (:meth:`IntruderTracker.step_batch`; 1: frame
        by frame). The batch starts each fit on a line through the last positions, not at the
        frame's own prediction, so centres differ from those frame by frame within their
        scatter (median 0.01-0.02 px, at most ~0.2 px on 400 frames of dense beds); which
        frames are found, flagged or searched is the same.

    Returns
    -------
    DataFrame
        ``frame`` plus :data:`flume.tracking.candidates.DETECTION_COLUMNS` in full-frame pixels, one row per
        frame where the intruder was found (no row where it was not: gaps stay gaps). ``attrs``
        holds ``frames_searched``, ``first_frame``, ``last_frame``, ``levels`` (dark, bright),
        ``frame_shape`` and ``searches`` (how many frames took the fast path, a window search
        and a full-frame search).
    """
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    settings = settings or TrackSettings()
    x_off, y_off = recording.roi_offset
    limits = TrackerLimits.from_settings(
        settings,
        diameter_px=diameter_px,
        step_px=diameter_px / 4 if step_px is None else float(step_px),
        fps=fps,
        every=every,
        max_row=None if max_row is None else max_row - y_off,
    )
    trk = IntruderTracker(limits)
    idx = recording.indices(start, stop, every)
    rows: list[dict] = []
    shape = None
    with single_threaded():
        frames = recording.iter_frames(start, stop, every)
        buf: list[tuple[int, np.ndarray]] = []
        for item in progress_bar(frames, len(idx), progress, "track"):
            # frames are fitted ``batch`` at a time (the fast path's NumPy calls shared by all
            # of them); only this many frames are held, never the recording
            buf.append(item)
            shape = item[1].shape
            if len(buf) < batch:
                continue
            _track_batch(trk, buf, rows)
            buf = []
        if buf:
            _track_batch(trk, buf, rows)
    df = pd.DataFrame(rows, columns=["frame", *DETECTION_COLUMNS])
    df["x_px"] += x_off
    df["y_px"] += y_off
    df["frame"] = df["frame"].astype(np.int64)
    df["reliable"] = df["reliable"].astype(bool)
    df.attrs.update(
        frames_searched=trk.t + 1,
        first_frame=idx[0] if len(idx) else None,
        last_frame=idx[-1] if len(idx) else None,
        levels=None if trk.levels is None else (trk.levels.dark, trk.levels.bright),
        frame_shape=None if shape is None else tuple(shape),
        searches=dict(trk.counts),
    )
    return df


def _track_batch(trk: IntruderTracker, buf: list[tuple[int, np.ndarray]], rows: list[dict]):
    """Frames ``buf`` (index, frame) through :meth:`IntruderTracker.step_batch`; the detections
    are appended to ``rows``."""
    frames = [f for _, f in buf]
    results = trk.step_batch(frames) if len(frames) > 1 else [trk.step(frames[0])]
    for (i, _), res in zip(buf, results):
        if res is not None:
            rows.append({"frame": int(i), **{k: res[k] for k in DETECTION_COLUMNS}})


def progress_bar(iterable, total: int, enabled: bool, desc: str):
    """``iterable`` wrapped in a tqdm bar of ``total`` frames when ``enabled``."""
    if not enabled:
        return iterable
    from tqdm.auto import tqdm  # lazy: tqdm's import costs ~0.1 s, only with a progress bar

    return tqdm(iterable, total=total, desc=desc, unit="frame", mininterval=1.0)
