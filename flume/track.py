"""The ``track`` stage: stream a recording, detect the opaque bead(s), link, write the trajectory.

Two modes (``--mode``):

``intruder`` (default)
    One opaque bead. The first frame where it is seen is searched whole (:func:`detect_opaque_beads`
    with the intruder diameter); afterwards only a window of ``search_window_d`` d_l (plus the
    largest displacement over the frames since the last detection) around the constant-velocity
    prediction is examined, so the cost per frame does not grow with the image. When the bead is
    lost for longer than the linking memory, the whole frame is searched again, at most twice per
    second of recording, so a lost or absent bead costs little and is never replaced by a guess.
    While the bead is followed frame by frame, the circle fit is first started at the prediction
    itself (no window threshold or distance transform, one sampling pass when the prediction is
    within ``converge_px``); the result is kept only when it passes a quality check (reliable,
    nominal size, >= 90 % of the disc visible, edges all round, close to the prediction), and the
    window search runs otherwise. OpenCV runs single-threaded during the loop: on these tiny arrays
    its worker pool only burns the core the read-ahead thread of ``Recording.iter_frames`` needs.
``all``
    Every opaque bead in every (strided) frame, linked with trackpy (mixtures, several intruders,
    the 2D real frames).

Outputs: ``tracks.csv`` and ``intruder.csv`` (coordinates of :mod:`flume.calibration`, the columns
of ``docs/architecture.md`` plus ``reliable``: False where the centre rests on too short a visible
arc or too small a visible fraction), overlays and trajectory figures in ``figures/``. A recording in
which no intruder is found, or which the intruder leaves, gives a partial result: the detections
there are, ``"status": "partial"`` and a message in the returned summary (and the CLI exits 1).
"""

from __future__ import annotations

import logging
import math
from collections import deque

import cv2
import numpy as np
import pandas as pd

from flume._opencv import single_threaded
from flume.detection import (
    DETECTION_COLUMNS,
    Levels,
    RayGeometry,
    detect_opaque_beads,
    estimate_levels,
    refine_bead,
)

__all__ = [
    "TRACK_COLUMNS",
    "detect_all",
    "to_physical",
    "track_intruder",
]

log = logging.getLogger(__name__)

#: columns of tracks.csv (intruder.csv adds depth_mm)
TRACK_COLUMNS = [
    "frame",
    "t_s",
    "particle",
    "x_px",
    "y_px",
    "x_mm",
    "z_mm",
    "sigma_px",
    "diameter_px",
    "visible_fraction",
    "reliable",
]


def _progress(iterable, total: int, enabled: bool, desc: str):
    if not enabled:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="frame", mininterval=1.0)


class _WindowTracker:
    """Streaming state of the intruder search: last positions, grey levels, apparent radius."""

    def __init__(
        self,
        diameter_px: float,
        *,
        window_d: float,
        step_px: float,
        max_row: float | None,
        min_visible_fraction: float,
        size_tolerance: float = 0.2,
        min_peak: float = 0.55,
    ):
        self.D = float(diameter_px)
        self.R0 = 0.5 * self.D
        self.rays = RayGeometry.for_radius(self.R0)
        self.window_half = window_d * self.D
        self.step_px = step_px  # largest displacement per stride [px]
        self.max_row = max_row
        self.min_vis = min_visible_fraction
        self.size_tol = size_tolerance
        self.min_peak = min_peak
        self.max_transmission = 0.2  # as detect_opaque_beads: an opaque interior is near black
        # fast path (_fast_refine): crop covering every ray sample, quality thresholds
        self.crop_half = math.ceil(float(self.rays.radii[-1])) + 2
        self.converge_px = 0.25  # [px] second sampling pass only if the first moved more
        # edge points on enough rays, all round the disc (in a dense bed most rays run into a
        # transparent bead's dark rim and give none: the full path then uses the same few)
        self.fast_min_edges = 12
        self.fast_max_spread = 0.7
        # of the disc: a partly covered bead stays on the fast path (the same refinement, its
        # reliability flag set the same way); the window search's distance-transform peak
        # fails where grey front-bead patches break the dark mask (occluded preset, seed 9)
        self.fast_min_visible = 0.6
        self.fast_max_shift_r = 0.25  # largest distance to the prediction [R]
        self.levels: Levels | None = None
        self.history: deque = deque(maxlen=2)  # (frame_number_in_strides, x, y)
        self.radii: deque = deque(maxlen=50)
        self._r_app: float | None = None

    @property
    def r_app(self) -> float:
        """Apparent radius [px]: median of the last well-seen fits (cached: read every frame)."""
        if self._r_app is None:
            self._r_app = float(np.median(self.radii)) if len(self.radii) >= 5 else self.R0
        return self._r_app

    def full_search(self, frame: np.ndarray) -> dict | None:
        levels = estimate_levels(frame, diameter_px=self.D)
        df = detect_opaque_beads(
            frame,
            diameter_px=self.D,
            levels=levels,
            max_row=self.max_row,
            min_visible_fraction=self.min_vis,
            size_tolerance=self.size_tol,
            rays=self.rays,
        )
        if df.empty:
            return None
        if len(df) > 1:
            log.warning(
                "intruder mode: %d opaque beads of the intruder's size in one frame; taking the "
                "best-seen one (use --mode all for several opaque beads)",
                len(df),
            )
        best = df.sort_values(["reliable", "visible_fraction", "score"], ascending=False).iloc[0]
        self.levels = levels
        return best.to_dict()

    def window_search(self, frame: np.ndarray, t: int) -> dict | None:
        """Search the window around the prediction for stride number ``t``."""
        assert self.levels is not None
        (t1, x1, y1) = self.history[-1]
        gap = t - t1
        if len(self.history) == 2 and self.history[0][0] == t1 - 1:
            _t0, x0, y0 = self.history[0]
            px, py = x1 + (x1 - x0) * gap, y1 + (y1 - y0) * gap
        else:
            px, py = x1, y1
        fallback = None
        if gap == 1:
            res, fallback = self._fast_refine(frame, px, py)
            if res is not None:
                return res
        res = self._window_peak_refine(frame, px, py, gap)
        # a bead covered by front beads can defeat the window's distance-transform peak (bright
        # holes in its dark mask) while the ray fit at the prediction still finds its visible arc:
        # that fit is kept, flagged unreliable, rather than a gap
        return res if res is not None else fallback

    def _window_peak_refine(self, frame: np.ndarray, px: float, py: float, gap: int) -> dict | None:
        """Threshold the window around (px, py), take the distance-transform peak, refine it."""
        H, W = frame.shape
        half = self.window_half + gap * self.step_px
        xa, xb = max(0, int(px - half)), min(W, int(px + half) + 1)
        ya, yb = max(0, int(py - half)), min(H, int(py + half) + 1)
        if xb - xa < 3 or yb - ya < 3:
            return None
        win = frame[ya:yb, xa:xb]
        thr = self.levels.threshold
        mask = (win < thr).astype(np.uint8) if win.dtype != np.uint8 else None
        if mask is None:
            _, mask = cv2.threshold(win, math.floor(thr), 1, cv2.THRESH_BINARY_INV)
        dist = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
        _, peak, _, (cx, cy) = cv2.minMaxLoc(dist)
        if peak < self.min_peak * self.R0:
            return None
        # refine on a float crop around the peak (absolute frame coordinates below)
        m = math.ceil(1.65 * self.R0) + 2
        gx, gy = xa + cx, ya + cy
        sa, sb = max(0, gx - m), min(W, gx + m + 1)
        ra, rb = max(0, gy - m), min(H, gy + m + 1)
        sub = frame[ra:rb, sa:sb].astype(np.float32)
        prior_sigma = 0.03 if len(self.radii) >= 5 else 0.1
        res = refine_bead(
            sub,
            float(gx - sa),
            float(gy - ra),
            rays=self.rays,
            levels=self.levels,
            radius_prior_px=self.r_app,
            radius_prior_sigma=prior_sigma,
            min_visible_fraction=self.min_vis,
        )
        if res is None or res["interior_transmission"] > self.max_transmission:
            return None
        res["x_px"] += sa
        res["y_px"] += ra
        res["score"] = peak / self.R0
        # the refinement's in-frame test used the crop; redo it against the frame
        if not (-0.5 <= res["x_px"] <= W - 0.5 and -0.5 <= res["y_px"] <= H - 0.5):
            return None
        if res["reliable"] and not (0 <= res["x_px"] < W and 0 <= res["y_px"] < H):
            res["reliable"] = False
        return res

    def _fast_refine(
        self, frame: np.ndarray, px: float, py: float
    ) -> tuple[dict | None, dict | None]:
        """Ray fit started at the prediction itself: (result, None) when it passes the quality
        check, else (None, fallback), the fallback being the same fit flagged unreliable when it
        is at least an opaque disc near the prediction (None otherwise).

        While the bead is followed frame by frame the constant-velocity prediction lies within a
        fraction of a pixel of the centre, so the thresholding, distance transform and integer
        peak of the window search (which only provide a start within R/2) can be skipped: the
        circle fit is started at the prediction and a second sampling pass is made only if the
        first moved the centre by more than ``converge_px``. The result is the one of the full
        path (same edge points and fit), so it is kept only when it is unambiguous: a reliable
        fit of the nominal size, most of the disc visible, edges seen all round, a centre close
        to the prediction. Anything else (partly hidden, touching beads, a jump) goes through the
        window search, with this fit as the fallback.
        """
        H, W = frame.shape
        m = self.crop_half
        xi, yi = round(px), round(py)
        sa, ra = xi - m, yi - m
        if sa < 0 or ra < 0 or xi + m + 1 > W or yi + m + 1 > H:
            return None, None
        sub = frame[ra : yi + m + 1, sa : xi + m + 1].astype(np.float32)
        res = refine_bead(
            sub,
            px - sa,
            py - ra,
            rays=self.rays,
            levels=self.levels,
            radius_prior_px=self.r_app,
            radius_prior_sigma=0.03 if len(self.radii) >= 5 else 0.1,
            min_visible_fraction=self.min_vis,
            converge_px=self.converge_px,
        )
        if res is None or res["interior_transmission"] > self.max_transmission:
            return None, None
        res["x_px"] += sa
        res["y_px"] += ra
        if math.hypot(res["x_px"] - px, res["y_px"] - py) > self.fast_max_shift_r * self.R0:
            return None, None
        # the distance-map peak is not computed here; a fully seen free disc scores ~1
        res["score"] = res["visible_fraction"]
        if (
            not res["reliable"]
            or res["n_edge"] < self.fast_min_edges
            or res["spread"] > self.fast_max_spread
            or res["visible_fraction"] < self.fast_min_visible
        ):
            return None, {**res, "reliable": False}
        return res, None

    def accept(self, res: dict | None, t: int, W: int, H: int) -> dict | None:
        if res is None:
            return None
        if abs(res["diameter_px"] - self.D) > self.size_tol * self.D:
            return None
        if res["visible_fraction"] < 0.5 * self.min_vis:
            return None
        if self.max_row is not None and res["y_px"] > self.max_row:
            return None
        self.history.append((t, res["x_px"], res["y_px"]))
        if res["reliable"] and res.get("arc_fraction", 0.0) > 0.5:
            self.radii.append(0.5 * res["diameter_px"])
            self._r_app = None
        return res


def track_intruder(
    recording,
    *,
    diameter_px: float,
    every: int = 1,
    start: int = 0,
    stop: int | None = None,
    window_d: float = 1.5,
    step_px: float | None = None,
    memory: int = 5,
    max_row: float | None = None,
    min_visible_fraction: float = 0.6,
    reacquire_every: int = 1,
    progress: bool = True,
) -> pd.DataFrame:
    """Detections of the single opaque intruder in every ``every``-th frame of a recording.

    Parameters
    ----------
    recording : flume.io.Recording
        Frames (cropped to the ROI; ``roi_offset`` is added back to the coordinates).
    diameter_px : float
        Intruder diameter d_l [px].
    every : int
        Frame stride [frames].
    start, stop : int
        Frame range (``stop`` exclusive; None: to the end).
    window_d : float
        Half-size of the search window around the prediction [d_l].
    step_px : float, optional
        Largest displacement per stride [px]; the window grows by it for every stride without a
        detection (default ``diameter_px / 4``).
    memory : int
        Strides without a detection after which the whole frame is searched again.
    max_row : float, optional
        Largest admissible centre row of the full frame [px] (the flume bottom row).
    min_visible_fraction : float
        Detections seeing less of their disc are marked ``reliable = False``.
    reacquire_every : int
        While lost, search the whole frame only every this many strides (a full search costs
        ~10-100 times a window search).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    DataFrame
        ``frame`` plus :data:`flume.detection.DETECTION_COLUMNS` in full-frame pixels, one row per
        frame where the intruder was found (no row where it was not: gaps stay gaps). ``attrs``
        holds ``frames_searched`` (int), ``frames`` (the list of searched frame numbers is not
        stored; ``first_frame``/``last_frame`` are) and ``levels`` (dark, bright grey levels).
    """
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    x_off, y_off = recording.roi_offset
    crop_max_row = None if max_row is None else max_row - y_off
    step = diameter_px / 4 if step_px is None else float(step_px)
    trk = _WindowTracker(
        diameter_px,
        window_d=window_d,
        step_px=step,
        max_row=crop_max_row,
        min_visible_fraction=min_visible_fraction,
    )
    idx = recording.indices(start, stop, every)
    rows = []
    lost_for: int | None = None  # strides since the last detection; None: never seen yet
    n = 0
    frame = None
    with single_threaded():
        for t, (i, frame) in enumerate(
            _progress(recording.iter_frames(start, stop, every), len(idx), progress, "track")
        ):
            n += 1
            H, W = frame.shape
            res = None
            if lost_for is not None and lost_for <= memory:
                res = trk.accept(trk.window_search(frame, t), t, W, H)
            elif lost_for is None or (lost_for - memory) % max(1, reacquire_every) == 0:
                found = trk.full_search(frame)
                if found is not None:
                    trk.history.clear()  # a re-acquisition: no velocity across the gap
                res = trk.accept(found, t, W, H)
            if res is None:
                lost_for = None if lost_for is None else lost_for + 1
                continue
            lost_for = 0
            rows.append({"frame": int(i), **{k: res[k] for k in DETECTION_COLUMNS}})
    df = pd.DataFrame(rows, columns=["frame", *DETECTION_COLUMNS])
    df["x_px"] += x_off
    df["y_px"] += y_off
    df["frame"] = df["frame"].astype(np.int64)
    df["reliable"] = df["reliable"].astype(bool)
    df.attrs.update(
        frames_searched=n,
        first_frame=idx[0] if len(idx) else None,
        last_frame=idx[-1] if len(idx) else None,
        levels=None if trk.levels is None else (trk.levels.dark, trk.levels.bright),
        frame_shape=None if frame is None else tuple(frame.shape),
    )
    return df


def detect_all(
    recording,
    *,
    diameter_px: float,
    every: int = 1,
    start: int = 0,
    stop: int | None = None,
    max_row: float | None = None,
    min_visible_fraction: float = 0.6,
    progress: bool = True,
) -> pd.DataFrame:
    """Every opaque bead of diameter ``diameter_px`` in every ``every``-th frame.

    The grey levels are estimated once, on the first frame, so that the threshold is the same for
    the whole recording. Returns ``frame`` plus :data:`flume.detection.DETECTION_COLUMNS` in
    full-frame pixels.
    """
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    x_off, y_off = recording.roi_offset
    crop_max_row = None if max_row is None else max_row - y_off
    rays = RayGeometry.for_radius(0.5 * diameter_px)
    idx = recording.indices(start, stop, every)
    levels = None
    parts = []
    for i, frame in _progress(
        recording.iter_frames(start, stop, every), len(idx), progress, "detect"
    ):
        if levels is None:
            levels = estimate_levels(frame, diameter_px=diameter_px)
        det = detect_opaque_beads(
            frame,
            diameter_px=diameter_px,
            levels=levels,
            max_row=crop_max_row,
            min_visible_fraction=min_visible_fraction,
            rays=rays,
        )
        det.insert(0, "frame", int(i))
        parts.append(det)
    cols = ["frame", *DETECTION_COLUMNS]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    df = df[cols]
    df["x_px"] = df["x_px"].astype(float) + x_off
    df["y_px"] = df["y_px"].astype(float) + y_off
    df["frame"] = df["frame"].astype(np.int64)
    df["reliable"] = df["reliable"].astype(bool)
    df.attrs.update(frames_searched=len(idx))
    return df


def to_physical(tracks: pd.DataFrame, calibration) -> pd.DataFrame:
    """``tracks`` with ``t_s``, ``x_mm``, ``z_mm`` (and ``depth_mm`` when the bed line is known),
    columns in the order of :data:`TRACK_COLUMNS`. ``calibration`` is a
    :class:`flume.calibration.Calibration`, or None (then the physical columns are NaN)."""
    if calibration is not None:
        out = calibration.to_physical(tracks)
    else:
        out = tracks.copy()
        for c in ("t_s", "x_mm", "z_mm"):
            out[c] = np.nan
    if "depth_mm" not in out:
        out["depth_mm"] = np.nan
    extra = [c for c in out.columns if c not in TRACK_COLUMNS and c != "depth_mm"]
    return out[[*TRACK_COLUMNS, "depth_mm", *extra]]
