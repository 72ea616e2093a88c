"""The optical-flow field of a recording, accumulated per frame gap (thesis IV.5 and appendix B).

The flow is stationary, so the vectors of the whole recording are summed:

1. :func:`flow_params`: the optical-flow parameters in pixels, from the experiment;
2. :func:`default_gaps` and :func:`plan_pairs`: the frame gaps (1, 2, 4, ...: deep grains move a
   fraction of a pixel per frame, larger gaps measure them) and the frame pairs of each;
3. :func:`accumulate_vectors`: each needed frame read once (:func:`schedule_frames`); per pair,
   Shi–Tomasi features on its first frame, pyramidal Lucas–Kanade with the forward–backward
   check and the outlier filters (:mod:`flume.velocity.opticalflow`); the vectors summed on a grid and in
   row histograms per gap (:mod:`flume.velocity.interpolate`), the :class:`FlowAccumulation`.

The velocity profile made from it is :mod:`flume.velocity.profile`.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from flume.config import Experiment, VelocitySettings
from flume.velocity.interpolate import GridBinner, RowHistogram
from flume.velocity.opticalflow import (
    FlowParams,
    filter_array,
    frame_features,
    pair_vectors,
    to_grey_u8,
    vector_positions,
)

if TYPE_CHECKING:
    from flume.io import FrameSequence

__all__ = [
    "FlowAccumulation",
    "FrameSchedule",
    "accumulate_vectors",
    "default_gaps",
    "flow_params",
    "plan_pairs",
    "schedule_frames",
]

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------------
# Parameters and pair planning
# --------------------------------------------------------------------------------------------------


def flow_params(exp: Experiment, settings: VelocitySettings | None = None) -> FlowParams:
    """Optical-flow parameters in pixels from the experiment and its velocity settings.

    Defaults derived from the experiment: the isolated-feature radius is one bed-grain diameter,
    the physical displacement limit is ``max_velocity_m_s`` or one bed-grain diameter per frame
    (the thesis' acquisition criterion, IV.5).
    """
    s = settings or exp.processing.velocity
    d_s_px = exp.d_s_px
    if s.max_velocity_m_s is not None:
        vmax_px = s.max_velocity_m_s * 1e3 / exp.recording.mm_per_px / exp.recording.fps
    else:
        vmax_px = d_s_px
    return FlowParams(
        max_corners=s.max_corners,
        quality_level=s.quality_level,
        min_distance_px=s.min_distance_px,
        win_size_px=s.win_size_px,
        pyramid_levels=s.pyramid_levels,
        fb_max_px=s.fb_max_px,
        max_displacement_px=vmax_px,
        isolated_radius_px=s.isolated_radius_px or d_s_px,
        isolated_min_neighbours=s.isolated_min_neighbours,
        deviation_tolerance=s.deviation_tolerance,
        vector_position=s.vector_position,
    )


def default_gaps(n_frames: int, max_gap: int | None = None, min_pairs: int = 4) -> list[int]:
    """Gaps 1, 2, 4, ... up to ``max_gap`` and so that even the largest gap has ``min_pairs``
    independent pairs (:func:`plan_pairs`; pass the merge's ``min_pairs``, or the largest gaps are
    computed for nothing).

    Raises
    ------
    ValueError
        If the recording has fewer than 2 frames.
    """
    if n_frames < 2:
        raise ValueError(f"recording has {n_frames} frame(s); the optical flow needs at least 2")
    top = n_frames - 1 if max_gap is None else min(int(max_gap), n_frames - 1)
    gaps = [1]
    # gap g has (n - 1) // g non-overlapping pairs (0, g), (g, 2g), ...
    while gaps[-1] * 2 <= top and (n_frames - 1) // (2 * gaps[-1]) >= min_pairs:
        gaps.append(gaps[-1] * 2)
    return gaps


def plan_pairs(
    n_frames: int, gaps: Sequence[int], pairs: int | None = None
) -> list[tuple[int, int]]:
    """The frame pairs (i0, i1) to process, sorted by their second frame.

    Gap g uses the non-overlapping pairs (0, g), (g, 2g), ...: every frame is used and the cost of
    all gaps together is below twice that of gap 1 alone. With ``pairs = N`` (> 0), a gap with more
    than N such pairs uses N start frames spread evenly over the recording instead: the cost is
    then bounded by N pairs per gap whatever the duration (an hour at 260 frames/s holds 940,000
    frames), while short recordings keep every frame. ``pairs`` None or 0: every frame.

    Raises
    ------
    ValueError
        If a gap is not in 1 .. n_frames - 1, or ``pairs`` < 0.
    """
    gaps = sorted({int(g) for g in gaps})
    if not gaps or gaps[0] < 1 or gaps[-1] > n_frames - 1:
        raise ValueError(
            f"gaps = {gaps}; expected frame gaps in 1 .. {n_frames - 1} for a recording of "
            f"{n_frames} frames"
        )
    if pairs is not None and pairs < 0:
        raise ValueError(f"pairs = {pairs}; expected at least 1 frame pair per gap, or 0 for all")
    plan = []
    for g in gaps:
        starts = range(0, n_frames - g, g)
        if pairs and len(starts) > pairs:
            starts = np.unique(np.linspace(0, n_frames - 1 - g, int(pairs)).astype(int))
        plan += [(int(a), int(a) + g) for a in starts]
    return sorted(set(plan), key=lambda p: (p[1], p[0]))


# --------------------------------------------------------------------------------------------------
# Accumulation over the recording
# --------------------------------------------------------------------------------------------------


@dataclass
class FlowAccumulation:
    """Vectors of a recording, summed on a grid per frame gap (the state of a streaming pass).

    Attributes
    ----------
    binners : dict of int to GridBinner
        Per gap: sums of (dx, dy) *per frame* [px/frame] on the grid (full-frame coordinates).
    n_pairs : dict of int to int
        Frame pairs processed per gap.
    fb_median_px : dict of int to float
        Median forward–backward error of the accepted vectors per gap [px].
    n_features_mean : float
        Mean number of features detected per first frame.
    frame_shape : (rows, cols)
        Shape of the (cropped) frames.
    roi_offset : (x0, y0)
        Offset of the cropped frames in the full frame [px].
    mean_image : ndarray or None
        Mean of the frames read (cropped), for the figures.
    row_hists : dict of int to RowHistogram
        Per gap: histograms of the streamwise displacement *over the gap* [px] per grid row, for
        the robust row medians.
    vectors : DataFrame or None
        Every accepted vector (``frame, gap_frames, x_px, y_px, dx_px, dy_px, fb_error_px``; full
        frame, displacement over the gap) when asked for with ``keep_vectors``.
    """

    binners: dict[int, GridBinner]
    n_pairs: dict[int, int]
    fb_median_px: dict[int, float]
    n_features_mean: float
    frame_shape: tuple[int, int]
    roi_offset: tuple[int, int]
    mean_image: np.ndarray | None = None
    vectors: pd.DataFrame | None = None
    skipped_pairs: list[tuple[int, int]] = field(default_factory=list)
    row_hists: dict[int, RowHistogram] = field(default_factory=dict)

    @property
    def gaps(self) -> list[int]:
        return sorted(self.binners)


@dataclass(frozen=True)
class FrameSchedule:
    """When each frame of a pair plan is read, used and released.

    Attributes
    ----------
    pairs_ending : dict of int to list of int
        Per frame: the first frames of the pairs it ends (ascending).
    last_use : dict of int to int
        Per needed frame: the last frame at which it is still needed.
    starts : frozenset of int
        The frames that begin a pair (features are detected on them).
    """

    pairs_ending: dict[int, list[int]]
    last_use: dict[int, int]
    starts: frozenset[int]

    @property
    def needed(self) -> list[int]:
        """Every frame of the plan, sorted."""
        return sorted(self.last_use)


def schedule_frames(plan: Sequence[tuple[int, int]]) -> FrameSchedule:
    """The :class:`FrameSchedule` of a pair plan (:func:`plan_pairs`)."""
    pairs_ending: dict[int, list[int]] = {}
    last_use: dict[int, int] = {}
    starts = set()
    for a, b in plan:
        pairs_ending.setdefault(b, []).append(a)
        last_use[a] = max(last_use.get(a, -1), b)
        last_use[b] = max(last_use.get(b, -1), b)
        starts.add(a)
    return FrameSchedule(pairs_ending, last_use, frozenset(starts))


class _GapSums:
    """Per frame gap: the grid sums of the vectors per frame, the row histograms of the
    displacement over the gap, the pairs counted and a histogram of the forward-backward error."""

    _FB_BINS = 200

    def __init__(
        self,
        gaps: Sequence[int],
        extent: tuple[float, float, float, float],
        step_px: float,
        params: FlowParams,
        frame_shape: tuple[int, int],
    ) -> None:
        self.binners = {g: GridBinner(extent, step_px, n_values=2) for g in gaps}
        # the largest displacement a vector may have over gap g bounds the histogram
        vlim = params.max_displacement_px or float(max(frame_shape))
        self.row_hists = {g: RowHistogram(self.binners[g].grid_y, limit_px=vlim * g) for g in gaps}
        self.n_pairs = dict.fromkeys(gaps, 0)
        self._fb_hist = {g: np.zeros(self._FB_BINS) for g in gaps}
        self._fb_edges = np.linspace(0.0, params.fb_max_px, self._FB_BINS + 1)
        self._fb_scale = self._FB_BINS / params.fb_max_px

    def add_pair(self, gap: int, arr: np.ndarray) -> None:
        """Count one pair of ``gap`` and add its vectors (full-frame ``x, y, dx, dy, fb``)."""
        self.n_pairs[gap] += 1
        if len(arr) == 0:
            return
        self.binners[gap].add(arr[:, 0], arr[:, 1], arr[:, 2:4] / gap)
        self.row_hists[gap].add(arr[:, 1], arr[:, 2])
        # uniform bins by index (np.histogram searches the edges: 10x the cost)
        k = np.minimum((arr[:, 4] * self._fb_scale).astype(np.intp), self._FB_BINS - 1)
        self._fb_hist[gap] += np.bincount(k, minlength=self._FB_BINS)

    @property
    def n_vectors(self) -> int:
        return sum(b.n_added for b in self.binners.values())

    def fb_medians(self) -> dict[int, float]:
        return {g: _hist_median(h, self._fb_edges) for g, h in self._fb_hist.items()}


def _frame_features(
    img: np.ndarray, params: FlowParams, mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Features of the first frame of a pair and the positions their vectors are reported at."""
    pts = frame_features(img, params, mask)
    return pts, vector_positions(img, pts, params)


def _pair_vectors(
    img0: np.ndarray,
    img1: np.ndarray,
    pts0: np.ndarray,
    at0: np.ndarray | None,
    gap: int,
    params: FlowParams,
) -> np.ndarray:
    """The filtered vectors (cropped frame: ``x, y, dx, dy, fb``) of a pair ``gap`` frames apart."""
    return filter_array(pair_vectors(img0, img1, pts0, params, gap=gap, report_xy=at0), params)


def _vectors_table(kept: list[np.ndarray]) -> pd.DataFrame:
    cols = ["frame", "gap_frames", "x_px", "y_px", "dx_px", "dy_px", "fb_error_px"]
    vectors = pd.DataFrame(np.concatenate(kept) if kept else np.empty((0, 7)), columns=cols)
    vectors[["frame", "gap_frames"]] = vectors[["frame", "gap_frames"]].astype(np.int64)
    return vectors


def accumulate_vectors(
    recording: FrameSequence,
    params: FlowParams | None = None,
    *,
    gaps: Sequence[int] = (1,),
    pairs: int | None = None,
    step_px: float = 2.0,
    mask: np.ndarray | None = None,
    keep_vectors: bool = False,
    mean_image: bool = True,
    progress: bool = False,
) -> FlowAccumulation:
    """Stream a recording once and sum its optical-flow vectors on a grid, one sum per frame gap.

    Each needed frame is read once (grey); features are detected on the first frame of each pair
    and kept, with the frame, only until the frame's last pair is done (:func:`schedule_frames`).

    Parameters
    ----------
    recording : Recording or sequence of 2-D arrays
        ``len(recording)`` frames, ``recording[i]`` a grey frame; ``roi_offset`` (x0, y0) is added
        to the positions if present.
    params : FlowParams, optional
        Optical-flow parameters (:func:`flow_params`).
    gaps : sequence of int
        Frame gaps (1: consecutive frames).
    pairs : int, optional
        At most this many pairs per gap, spread over the recording (:func:`plan_pairs`; None or
        0: every frame).
    step_px : float
        Grid step [px].
    mask : (H, W) ndarray, optional
        Where features may be detected (cropped-frame coordinates).
    keep_vectors : bool
        Also return every vector as a DataFrame (memory grows with the recording; for tests).
    mean_image : bool
        Also average the frames read (for the figure).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    FlowAccumulation

    Raises
    ------
    ValueError
        If the recording is too short, the frames have too few features, or no vector survives.
    """
    params = params or FlowParams()
    plan = plan_pairs(len(recording), gaps, pairs)
    gaps = sorted({b - a for a, b in plan})
    schedule = schedule_frames(plan)
    # every gap's plan starts at frame 0: read it once, from the stream the loop goes on with
    frames = _read_frames(recording, schedule.needed)
    i0, frame0 = next(frames)
    first = to_grey_u8(frame0, name=f"frame {i0}")
    h, w = first.shape
    x0, y0 = getattr(recording, "roi_offset", (0, 0))
    sums = _GapSums(gaps, (x0, y0, x0 + w - 1, y0 + h - 1), step_px, params, (h, w))

    cache: dict[int, tuple[np.ndarray, np.ndarray | None, np.ndarray | None]] = {}
    kept: list[np.ndarray] = []
    skipped: list[tuple[int, int]] = []
    n_feat: list[int] = []
    acc_img = np.zeros((h, w), np.float64) if mean_image else None
    n_img = 0
    bar = tqdm(total=len(plan), desc="velocity", unit="pair") if progress else None
    try:
        for i, frame in itertools.chain([(i0, frame0)], frames):
            img = first if i == i0 else to_grey_u8(frame, name=f"frame {i}")
            if img.shape != (h, w):
                raise ValueError(f"frame {i} has shape {img.shape}; expected {(h, w)} like frame 0")
            if acc_img is not None:
                acc_img += img
                n_img += 1
            pts = at = None
            if i in schedule.starts:
                pts, at = _frame_features(img, params, mask)
                n_feat.append(len(pts))
            cache[i] = (img, pts, at)
            for a in schedule.pairs_ending.get(i, ()):
                g = i - a
                img0, pts0, at0 = cache[a]
                if pts0 is None or len(pts0) < 3:
                    skipped.append((a, i))
                    log.warning(
                        "frames %d-%d skipped: %d features on frame %d (expected at least 3)",
                        a,
                        i,
                        0 if pts0 is None else len(pts0),
                        a,
                    )
                    continue
                arr = _pair_vectors(img0, img, pts0, at0, g, params)
                if len(arr):
                    arr[:, 0] += x0
                    arr[:, 1] += y0
                sums.add_pair(g, arr)
                if bar is not None:
                    bar.update(1)
                if keep_vectors and len(arr):
                    kept.append(np.column_stack([np.full(len(arr), a), np.full(len(arr), g), arr]))
            for j in [j for j in cache if schedule.last_use[j] <= i]:
                del cache[j]
    finally:
        if bar is not None:
            bar.close()

    if skipped and len(skipped) == len(plan):
        raise ValueError(
            f"{_name(recording)}: every frame pair had fewer than 3 good features to track "
            f"(quality_level={params.quality_level}); is the recording blank or the ROI wrong?"
        )
    if sums.n_vectors == 0:
        raise ValueError(
            f"{_name(recording)}: no optical-flow vector passed the checks over {len(plan)} frame "
            f"pairs (fb_max_px={params.fb_max_px}, max displacement {params.max_displacement_px} "
            "px/frame); the frames may be unrelated or the texture too poor"
        )
    return FlowAccumulation(
        binners=sums.binners,
        n_pairs=sums.n_pairs,
        fb_median_px=sums.fb_medians(),
        n_features_mean=float(np.mean(n_feat)) if n_feat else 0.0,
        frame_shape=(h, w),
        roi_offset=(int(x0), int(y0)),
        mean_image=None if acc_img is None else (acc_img / max(n_img, 1)).astype(np.float32),
        vectors=_vectors_table(kept) if keep_vectors else None,
        skipped_pairs=skipped,
        row_hists=sums.row_hists,
    )


def _name(recording) -> str:
    return str(getattr(recording, "source", "recording"))


def _read_frames(recording, needed: list[int]) -> Iterable[tuple[int, np.ndarray]]:
    """Yield (index, frame) for the sorted ``needed`` indices, each read once."""
    contiguous = needed == list(range(needed[0], needed[-1] + 1))
    if contiguous and hasattr(recording, "iter_frames"):
        yield from recording.iter_frames(needed[0], needed[-1] + 1)
    else:
        for i in needed:
            yield i, recording[i]


def _hist_median(hist: np.ndarray, edges: np.ndarray) -> float:
    c = np.cumsum(hist)
    if c[-1] == 0:
        return float("nan")
    k = int(np.searchsorted(c, 0.5 * c[-1]))
    return float(0.5 * (edges[k] + edges[k + 1]))
