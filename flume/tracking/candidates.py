"""Opaque-bead candidates in one backlit frame: the grey levels and where the discs are.

Image physics (thesis IV.5): the flume is lit from behind, so an opaque bead blocks the backlight
and is the darkest object of the frame, while transparent beads have a bright interior and only a
thin dark rim, the water line is a thin dark band and the flume base a wide one. The diameter of the
opaque beads in pixels is known from the experiment (``d_l_mm / mm_per_px``).

1. **Grey levels** (:func:`estimate_levels`), from the frame itself: the backlight level is a high
   percentile of the frame; the opaque level is the darkest box-averaged patch of half a bead
   diameter. Pixels darker than their midpoint are "dark". A frame whose darkest patch still
   transmits more than ``max_transmission`` of the backlight holds no opaque bead.
2. **Candidates** (:func:`disc_peaks`, every bead of a 2D bed): the Euclidean distance
   transform of the dark mask peaks near the centre of every
   disc, with height ~R, even when beads touch (the neck between two touching discs is much
   thinner than a disc), whereas rims, the water line and noise are thin (peak << R). Peaks above
   ``min_peak`` R and at least ``min_separation`` D apart are kept (non-maximum suppression).
   For a single bead in a dense 3D bed, :func:`find_disc_cores` (a matched filter of the disc's
   core at the opaque level, :meth:`Levels.opaque_threshold`) is used instead: there the whole
   bed is darker than the midpoint.

The sub-pixel centre of a candidate is :mod:`flume.tracking.refine` (one bead) and
:mod:`flume.tracking.refine_batch` (one bead in several frames at once) and
:mod:`flume.tracking.refine_frame` (every candidate of a frame at once); every bead of a frame,
candidates and refinement together, is :func:`flume.tracking.every_bead.detect_opaque_beads`.

Coordinates are those of the array passed in: ``x_px`` = column, ``y_px`` = row, origin at the
centre of the top-left pixel. Adding the ROI offset back is the caller's job.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "DETECTION_COLUMNS",
    "Levels",
    "disc_peaks",
    "estimate_levels",
    "find_disc_cores",
    "greedy_keep",
]

log = logging.getLogger(__name__)

#: columns of a detection table, in order
DETECTION_COLUMNS = [
    "x_px",
    "y_px",
    "sigma_px",
    "diameter_px",
    "visible_fraction",
    "score",
    "reliable",
]


@dataclass(frozen=True)
class Levels:
    """Grey levels of one recording (or frame).

    Attributes
    ----------
    dark : float
        Grey level of an opaque bead interior.
    bright : float
        Grey level of the unobstructed backlight.
    """

    dark: float
    bright: float

    @property
    def threshold(self) -> float:
        """Midpoint: pixels darker than this belong to an opaque object."""
        return 0.5 * (self.dark + self.bright)

    @property
    def transmission(self) -> float:
        """Fraction of the backlight that the darkest patch lets through (0 for black)."""
        return self.dark / max(self.bright, 1e-9)

    def opaque_threshold(self, max_transmission: float) -> float:
        """Grey level below which a pixel is the opaque bead itself: halfway between its
        interior and the darkest a non-opaque object gets (``max_transmission`` of the
        backlight). Unlike :attr:`threshold`, a grey bed (dense overlaps of transparent beads
        passing 30-60 % of the backlight) stays above it."""
        return self.dark + 0.5 * max(max_transmission * self.bright - self.dark, 0.0)


def find_disc_cores(
    img: np.ndarray, *, radius_px: float, threshold: float, max_cores: int = 3
) -> list[tuple[int, int, float]]:
    """Centres of the regions where a disc of ``radius_px`` is opaque, best first.

    A matched filter of the disc's core: the share of pixels darker than ``threshold`` in a
    square of side 1.25 R (about the area of a disc of radius 0.7 R) around every pixel, by a
    box filter (constant cost per pixel). A free opaque disc scores 1 at its centre, one half
    covered by beads in front of it about 0.5; rims, lines and dark specks of a dense bed are
    thinner than the core and score little. Returns up to ``max_cores`` ``(row, col, share)``
    with a share of at least one half, at least R apart.
    """
    k = max(3, 2 * round(0.625 * radius_px) + 1)
    if img.shape[0] < k or img.shape[1] < k:
        return []
    if img.dtype == np.uint8:
        _, mask = cv2.threshold(img, math.floor(threshold), 1.0, cv2.THRESH_BINARY_INV)
        mask = mask.astype(np.float32)
    else:
        mask = (img < threshold).astype(np.float32)
    share = cv2.boxFilter(mask, -1, (k, k), normalize=True, borderType=cv2.BORDER_CONSTANT)
    out: list[tuple[int, int, float]] = []
    for _ in range(max_cores):
        _, peak, _, (cx, cy) = cv2.minMaxLoc(share)
        if peak < 0.5:
            break
        out.append((cy, cx, float(peak)))
        r = math.ceil(radius_px)
        share[max(0, cy - r) : cy + r + 1, max(0, cx - r) : cx + r + 1] = 0.0
    return out


def estimate_levels(
    frame: np.ndarray, *, diameter_px: float, bright_percentile: float = 99.0
) -> Levels:
    """Backlight and opaque grey levels of a frame.

    Parameters
    ----------
    frame : (H, W) ndarray
        Grey frame.
    diameter_px : float
        Opaque bead diameter [px]; the dark level is the minimum of a box average over D/2, which a
        bead interior fills but a rim, a line or a noisy pixel does not.
    bright_percentile : float
        Percentile of the frame taken as the backlight level [%].
    """
    img = as_float(frame)
    bright = float(np.percentile(img, bright_percentile))
    k = max(3, round(0.5 * diameter_px))
    dark = float(cv2.blur(img, (k, k)).min())
    return Levels(dark=dark, bright=bright)


def as_float(frame: np.ndarray) -> np.ndarray:
    if frame.ndim != 2:
        raise ValueError(f"expected a 2-D grey frame, got an array of shape {frame.shape}")
    return frame if frame.dtype == np.float32 else frame.astype(np.float32)


def disc_peaks(dist: np.ndarray, min_value: float, min_distance: float) -> np.ndarray:
    """Local maxima of the distance map above ``min_value``, greedily at least ``min_distance``
    apart (highest first). Returns (M, 2) array of (row, col)."""
    k = max(3, int(2 * np.floor(min_distance / 2) + 1))
    dil = cv2.dilate(dist, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    cand = np.argwhere((dist >= dil) & (dist >= min_value))
    if cand.size == 0:
        return cand
    order = np.argsort(-dist[cand[:, 0], cand[:, 1]], kind="stable")
    cand = cand[order]
    # Plateaus and near-ties give several maxima per disc: suppress by distance, greedily in
    # that order
    return cand[greedy_keep(cand, min_distance)]


def greedy_keep(points: np.ndarray, min_distance: float) -> np.ndarray:
    """Greedy suppression in the order of ``points`` (M, 2), best first: a point is kept when no
    kept earlier one is nearer than ``min_distance`` (squared distances compared strictly, in
    the points' own units). Returns the (M,) bool mask of the kept points.

    The close pairs come from a KD-tree (searched a hair wider, then the exact test): a dense 2D
    frame has ~700 candidates, and comparing each with every kept one in Python cost half a
    second per frame."""
    # imported here: only --mode all and the peak search of crowded frames need it, and loading
    # scipy.spatial is ~0.3-0.5 s of every `flume track` run's fixed cost
    from scipy.spatial import cKDTree

    points = np.asarray(points)
    d2_min = min_distance**2
    pairs = cKDTree(points).query_pairs(min_distance * (1 + 1e-9), output_type="ndarray")
    if len(pairs):
        diff = points[pairs[:, 0]] - points[pairs[:, 1]]
        pairs = pairs[(diff * diff).sum(axis=1) < d2_min]
    kept = [True] * len(points)
    if len(pairs):
        # the later point of a pair is suppressed by the earlier one if that one is kept; the
        # pairs taken by their later point in order, so that the earlier one is decided first.
        # Why a loop on lists: the rule is sequential, and only the points of close pairs
        # (a few hundred per frame) are visited (one NumPy scalar access each cost ~7 ms a frame)
        later = pairs.max(axis=1)
        earlier = pairs.min(axis=1)
        order = np.argsort(later, kind="stable")
        for i, j in zip(later[order].tolist(), earlier[order].tolist()):
            if kept[j]:
                kept[i] = False
    return np.array(kept, dtype=bool)
