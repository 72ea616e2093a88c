"""The bed line of a recording (thesis IV.5, "Water line and bed line detection").

The toolkit's bed line is the elevation where the time-averaged solid fraction, seen through the
flume width, falls to half its bulk value: the half-absorbance level of the time-averaged log
image (``bed_definition = "half-solid-fraction"``, :func:`measure_bed_line`). The thesis'
enduring-contact limit below stays available (``bed_definition = "enduring-contact"``).

Found once per recording (:func:`measure_bed_line`), from the time-averaged and time-variance
images of a frame sample (:class:`FrameMoments`). The lines are measured before tracking, so the
intruder is not known yet; being opaque among transparent bed beads, it is found in each frame as
a blob darker than an opaque bead's interior, as wide as the intruder (:func:`opaque_cover`), and
each pixel of the mean log image is averaged over the frames where it is not covered: the
intruder's streak as it rises does not count as bed. The levels of the half-solid-fraction line
(clear water, settled bed) are column means of that image, the average through the width and
along the flow that the definition takes.

The thesis defines the bed line as the limit between beads in enduring contact and the saltating
layer above, found at a grey level "below which beads are always in contact", chosen by eye. The
automatic default (:func:`bed_grey_level_auto`) is reproducible: from the mean image ``M`` and
standard deviation image ``S``, both smoothed over one bed-bead diameter, and their column medians
``m(row)``, ``s(row)`` below the water line:

- the saltating layer is where ``s`` peaks (beads come and go); clear water ``W`` is the brightest
  ``m`` between the water line and that peak; the settled bed ``K`` is the median of ``m`` below
  the peak where ``s`` has fallen under half of its peak;
- ``G_b = K + (1 - occupancy) (W - K)``: the mean grey level of a pixel covered by beads a fraction
  ``occupancy`` of the time (default 0.5, ``bed_occupancy``).

The line is then found "the same way" as the water line (:func:`detect_bed_line`): ``M``
thresholded at ``G_b``, its gradient, a watershed seeded just below the water line
(:func:`bed_search_top`) and at the bottom of the ROI, one line per column, refined to the
sub-pixel crossing of ``G_b``. Its spread (:func:`bed_line_spread`) is the standard deviation over
``n_blocks`` consecutive blocks of the frame sample, each giving its own mean image and bed line.
The user can set ``G_b`` (``bed_grey_level``) as in the thesis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from flume.lines.waterline import bridge_gaps, watershed_below

__all__ = [
    "BED_DEFINITIONS",
    "BedLine",
    "FrameMoments",
    "bed_grey_level_auto",
    "bed_line_spread",
    "bed_search_top",
    "detect_bed_line",
    "measure_bed_line",
    "opaque_cover",
]


class FrameMoments:
    """Running sums of frames and squared frames over a sample, in blocks of consecutive frames:
    the mean and standard-deviation images and a mean image per block.

    The sums are exact for uint8 frames: float32 holds integers up to 2^24, i.e. 65,000 frames of
    255 per block sum, and 258 frames of 255^2 for the squares, which are flushed into float64
    every 256 frames.

    Parameters
    ----------
    shape : (rows, cols)
        Frame shape.
    n_frames : int
        Frames of the sample (the blocks split them evenly).
    n_blocks : int
        Blocks of consecutive frames (at most ``n_frames``).
    opaque_grey : float, optional
        Grey level of an opaque bead's interior: the pixels under an opaque bead
        (:func:`opaque_cover`) are left out of the mean log image, each pixel averaged over the
        frames where it is seen (:meth:`mean_log_image`). Default: every pixel of every frame.
    opaque_px : float, optional
        Opaque-bead diameter [px] (required with ``opaque_grey``).
    opaque_stop_row : int, optional
        Rows from this one down are not searched for opaque beads (the flume base).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        n_frames: int,
        n_blocks: int = 1,
        *,
        opaque_grey: float | None = None,
        opaque_px: float | None = None,
        opaque_stop_row: int | None = None,
    ) -> None:
        if n_frames < 1:
            raise ValueError(f"FrameMoments: n_frames = {n_frames}; expected at least 1 frame")
        self.n_frames = int(n_frames)
        self.n_blocks = max(1, min(int(n_blocks), self.n_frames))
        self.block_of = np.minimum(
            np.arange(self.n_frames) * self.n_blocks // self.n_frames, self.n_blocks - 1
        )
        self.block_sums = np.zeros((self.n_blocks, *shape), np.float32)
        self.block_log_sums = np.zeros((self.n_blocks, *shape), np.float32)
        self._log = np.zeros(shape, np.float32)
        self.n_added = 0
        # frames added per block: fewer than planned when the bad-frames policy skips some
        self.block_n = np.zeros(self.n_blocks, np.int64)
        self._squares = np.zeros(shape, np.float64)
        self._squares32 = np.zeros(shape, np.float32)
        # ln(grey + 1) of every 8-bit grey level, made by cv2.log itself so that a lookup gives
        # the same values as the per-pixel log of a float frame, without its float copy per frame
        self._log_lut = cv2.log(np.arange(256, dtype=np.float32) + np.float32(1.0)).reshape(1, 256)
        # frames per block in which each pixel was under an opaque bead (left out of the log mean)
        self.opaque_grey = None if opaque_grey is None else float(opaque_grey)
        self.opaque_px = float(opaque_px or 0.0)
        self.opaque_stop_row = opaque_stop_row
        self.block_opaque_n = None
        if self.opaque_grey is not None and self.opaque_px > 0:
            self.block_opaque_n = np.zeros((self.n_blocks, *shape), np.uint16)

    def add(self, frame: np.ndarray) -> None:
        """Add the next frame of the sample (into its block)."""
        j = self.n_added
        if j >= self.n_frames:
            raise ValueError(f"FrameMoments: more than the {self.n_frames} frames planned")
        cv2.accumulateSquare(frame, self._squares32)
        cv2.accumulate(frame, self.block_sums[self.block_of[j]])
        self.block_n[self.block_of[j]] += 1
        # log of the transmitted light (+1: a black pixel stays finite), summed like the frames
        if frame.dtype == np.uint8:
            cv2.LUT(frame, self._log_lut, dst=self._log)
        else:
            cv2.log(frame.astype(np.float32) + np.float32(1.0), self._log)
        cv2.accumulate(self._log, self.block_log_sums[self.block_of[j]])
        if self.block_opaque_n is not None:
            self._leave_out_opaque(frame, self.block_of[j])
        if j % 256 == 255:
            self._flush()
        self.n_added += 1

    def _leave_out_opaque(self, frame: np.ndarray, block: int) -> None:
        """Take the pixels under an opaque bead out of this frame's log sum and count them."""
        box = opaque_cover(frame, self.opaque_grey, self.opaque_px, self.opaque_stop_row)
        if box is None:
            return
        (y0, y1, x0, x1), cover = box
        sums = self.block_log_sums[block, y0:y1, x0:x1]
        sums -= np.where(cover, self._log[y0:y1, x0:x1], np.float32(0.0))
        self.block_opaque_n[block, y0:y1, x0:x1] += cover

    def _flush(self) -> None:
        self._squares += self._squares32
        self._squares32[:] = 0

    def mean_image(self) -> np.ndarray:
        """Per-pixel mean over the sample (float64)."""
        return self.block_sums.sum(axis=0, dtype=np.float64) / max(self.n_added, 1)

    def std_image(self) -> np.ndarray:
        """Per-pixel standard deviation over the sample (float64)."""
        self._flush()
        mean = self.mean_image()
        return np.sqrt(np.maximum(self._squares / max(self.n_added, 1) - mean**2, 0.0))

    def block_means(self) -> list[np.ndarray]:
        """Mean image of each block (float32)."""
        return [self.block_sums[k] / max(int(self.block_n[k]), 1) for k in range(self.n_blocks)]

    def mean_log_image(self) -> np.ndarray:
        """Per-pixel mean of ``ln(grey + 1)`` over the sample (float64): minus the time-averaged
        absorbance, up to the backlight's constant.

        With ``opaque_grey``, each pixel is averaged over the frames where no opaque bead covers
        it (:func:`opaque_cover`); a pixel covered in every frame is 0 (black)."""
        total = self.block_log_sums.sum(axis=0, dtype=np.float64)
        return _mean_where_seen(total, self.n_added, self._opaque_n())

    def block_log_means(self) -> list[np.ndarray]:
        """Mean ``ln(grey + 1)`` image of each block (float32), opaque beads left out as in
        :meth:`mean_log_image`."""
        return [
            _mean_where_seen(
                self.block_log_sums[k],
                int(self.block_n[k]),
                None if self.block_opaque_n is None else self.block_opaque_n[k],
            ).astype(np.float32)
            for k in range(self.n_blocks)
        ]

    def _opaque_n(self) -> np.ndarray | None:
        if self.block_opaque_n is None:
            return None
        return self.block_opaque_n.sum(axis=0, dtype=np.int64)

    def opaque_time_fraction(self) -> np.ndarray | None:
        """Per pixel, the fraction of the frames in which an opaque bead covered it (None when
        opaque beads are not left out)."""
        n = self._opaque_n()
        return None if n is None else n / max(self.n_added, 1)


def _mean_where_seen(total: np.ndarray, n: int, n_hidden: np.ndarray | None) -> np.ndarray:
    """``total`` over the frames in which a pixel was not hidden (0 where it always was)."""
    if n_hidden is None:
        return total / max(n, 1)
    seen = n - n_hidden.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(seen > 0, total / np.maximum(seen, 1.0), 0.0)


def opaque_cover(
    frame: np.ndarray, grey_level: float, diameter_px: float, stop_row: int | None = None
) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    """Pixels of a frame under an opaque bead: the blobs darker than ``grey_level`` that survive
    an opening with a disc of half the bead's diameter (thin dark rims of transparent beads do
    not), dilated by a tenth of the diameter.

    Found on the frame decimated to about eight pixels per bead diameter (the blobs are large;
    the cost is a fiftieth of the full frame's), then brought back to full resolution inside the
    bounding box of the blobs only.

    Parameters
    ----------
    frame : (M, N) ndarray
        Grey frame.
    grey_level : float
        Grey level below which a pixel can be an opaque bead's interior [grey].
    diameter_px : float
        Opaque-bead diameter [px].
    stop_row : int, optional
        Rows from this one down are left out (the dark flume base under the bed).

    Returns
    -------
    ((y0, y1, x0, x1), (y1 - y0, x1 - x0) uint8 ndarray of 0/1) or None
        The bounding box of the covered pixels and the cover inside it; None if there is none.
    """
    step = max(1, int(diameter_px // 8))
    # every step-th pixel exactly (a strided copy), so the box maps back without offset
    small = np.ascontiguousarray(frame[:stop_row:step, ::step])
    dark = cv2.compare(small, float(grey_level), cv2.CMP_LT)  # 0 / 255
    k = max(3, round(0.5 * diameter_px / step) | 1)
    blobs = cv2.morphologyEx(
        dark, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    )
    if not cv2.countNonZero(blobs):
        return None
    grow = max(1, round(0.1 * diameter_px / step))
    blobs = cv2.dilate(blobs, np.ones((2 * grow + 1, 2 * grow + 1), np.uint8))
    x, y, w, h = cv2.boundingRect(blobs)
    h_img, w_img = frame.shape[:2]
    y0, x0 = y * step, x * step
    y1, x1 = min(h_img, (y + h) * step), min(w_img, (x + w) * step)
    patch = np.ascontiguousarray(blobs[y : y + h, x : x + w]) // 255
    # an integer zoom: each small pixel becomes exactly its step x step block
    cover = cv2.resize(patch, (w * step, h * step), interpolation=cv2.INTER_NEAREST)
    return (y0, y1, x0, x1), cover[: y1 - y0, : x1 - x0]


def _sobel_magnitude(img: np.ndarray) -> np.ndarray:
    """``skimage.filters.sobel`` (kernels [1, 2, 1] / 4 x [1, 0, -1], mirrored border, magnitude
    ``sqrt((gx^2 + gy^2) / 2)``) with OpenCV, in float32; exactly 0 where the image is flat."""
    kw = {"ksize": 3, "scale": 0.25, "borderType": cv2.BORDER_REFLECT}
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, **kw)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, **kw)
    return np.sqrt((gx * gx + gy * gy) * np.float32(0.5))


def _smooth_along(img: np.ndarray, d_s_px: float) -> np.ndarray:
    """An image smoothed over one bead diameter along the flow (float32)."""
    k = max(1.0, d_s_px / 2.0)
    return cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigmaX=k, sigmaY=1.0)


def _profiles(mean_img: np.ndarray, std_img: np.ndarray, d_s_px: float, level_stat: str = "median"):
    """Column medians (``level_stat = "mean"``: the mean image's column means) of the mean and
    std images smoothed over one bead diameter."""
    m, s = _smooth_along(mean_img, d_s_px), _smooth_along(std_img, d_s_px)
    stat = np.mean if level_stat == "mean" else np.median
    return stat(m, axis=1), np.median(s, axis=1)


def bed_grey_level_auto(
    mean_img: np.ndarray,
    std_img: np.ndarray,
    *,
    top_row: int,
    d_s_px: float,
    occupancy: float = 0.5,
    bottom_row: int | None = None,
    water_row: float | None = None,
    min_contrast: float = 5.0,
    image_label: str = "mean image",
    level_stat: str = "median",
) -> dict[str, float]:
    """Automatic bed grey level G_b from the time-averaged and time-variance images.

    Parameters
    ----------
    mean_img, std_img : (M, N) ndarray
        Per-pixel mean and standard deviation of the grey level over the frame sample.
    top_row : int
        First row below the water line (ROI rows); the search starts there.
    d_s_px : float
        Bed-bead diameter [px] (smoothing scale).
    occupancy : float
        Fraction of the time a pixel at the bed line is covered by beads (0 < occupancy < 1).
    bottom_row : int, optional
        Row of the flume bottom (ROI rows); rows within half a bead of it and below are left out,
        so the dark flume base does not count as bed.
    water_row : float, optional
        Mean water-line row: clear water is looked for from there down (``top_row`` may already
        be in the saltating layer of a shallow flow); default ``top_row``.
    min_contrast : float
        Smallest water-to-bed difference of ``mean_img`` that is a bed (in its units: 5 grey
        levels on a grey image).
    image_label : str
        What ``mean_img`` is, in the error message.
    level_stat : {"median", "mean"}
        How a row of ``mean_img`` is summarised over the columns for W and K. The mean is the
        average through the width and along the flow that the half-solid-fraction definition
        takes; the median of a bed of black beads and bright gaps leans to the black.

    Returns
    -------
    dict
        ``grey_level`` (G_b), ``water_grey`` (W), ``bed_grey`` (K), ``std_peak_row``.

    Raises
    ------
    ValueError
        If there is no darker bed below the water line.
    """
    if not 0 < occupancy < 1:
        raise ValueError(f"bed_occupancy = {occupancy!r}; expected a fraction in (0, 1)")
    m, s = _profiles(mean_img, std_img, d_s_px, level_stat)
    if bottom_row is not None:
        stop = int(bottom_row - 0.5 * d_s_px)
        if stop <= top_row + 3:
            raise ValueError(
                f"no room for a bed: the flume bottom (row {bottom_row}) is at most half a bead "
                f"below the water line search (row {top_row}); check recording.bottom_row"
            )
        m, s = m[:stop], s[:stop]
    n = m.size
    top_row = int(np.clip(top_row, 0, n - 3))
    peak = top_row + int(np.argmax(s[top_row:]))
    w0 = top_row if water_row is None else int(np.clip(np.ceil(water_row), 0, peak))
    water = float(np.max(m[w0 : peak + 1]))
    s_floor = float(np.percentile(s[peak:], 10))
    settled = np.flatnonzero(s[peak:] < s_floor + 0.5 * (s[peak] - s_floor)) + peak
    if settled.size == 0:
        settled = np.arange(peak, n)
    bed = float(np.median(m[settled]))
    if water - bed < min_contrast:
        raise ValueError(
            f"no bed below the water line: the {image_label} goes from {water:.3g} (water) to "
            f"{bed:.3g} below row {peak}, less than {min_contrast:g} apart; expected a darker "
            "granular bed (check the ROI, or set bed_grey_level)"
        )
    grey = bed + (1.0 - occupancy) * (water - bed)
    return {"grey_level": grey, "water_grey": water, "bed_grey": bed, "std_peak_row": float(peak)}


def detect_bed_line(
    mean_img: np.ndarray,
    *,
    grey_level: float,
    top_row: int,
    d_s_px: float,
    bottom_row: int | None = None,
    object_px: float | None = None,
) -> np.ndarray:
    """Bed-line row per column from a time-averaged image, by thresholding and a watershed.

    Parameters
    ----------
    mean_img : (M, N) ndarray
        Time-averaged grey level.
    grey_level : float
        G_b: below it, beads are in enduring contact.
    top_row : int
        A row in the water just below the water line (seed "above").
    d_s_px : float
        Bed-bead diameter [px]; the mean image is smoothed over it along the flow.
    bottom_row : int, optional
        Last row of the bed to consider (seed "below"); default the last ROI row.
    object_px : float, optional
        Width of an object that is not bed [px] (the intruder): bumps and pockets of the line
        narrower than it are filtered out (default: two bed beads).

    Returns
    -------
    (N,) ndarray of float
        Row of the bed line per column [px, ROI rows, sub-pixel], NaN where undetermined.

    Raises
    ------
    ValueError
        If the mean image is never darker than ``grey_level`` below ``top_row``.
    """
    m = _smooth_along(mean_img, d_s_px)
    r1 = m.shape[0] if bottom_row is None else int(min(bottom_row, m.shape[0] - 1)) + 1
    r0 = int(np.clip(top_row, 0, r1 - 3))
    sub = m[r0:r1]
    bed = sub < grey_level
    if not bed.any(axis=0).mean() > 0.5:
        raise ValueError(
            f"no bed line: below row {r0} the mean image is darker than the bed grey level "
            f"{grey_level:.1f} in only {100 * bed.any(axis=0).mean():.0f} % of the columns; "
            "expected a dark bed under the water (check the ROI or bed_grey_level)"
        )
    # thesis: thresholded image -> gradient -> watershed seeded above and below
    elev = _sobel_magnitude(cv2.GaussianBlur(bed.astype(np.float32), (0, 0), 1.0))
    if bed[0].all() or not bed[-1].any():
        raise ValueError(
            f"no bed line between rows {r0} and {r1 - 1}: the top row must be water (brighter than "
            f"{grey_level:.1f}) and the bottom row bed (darker); check the ROI or bed_grey_level"
        )
    below = watershed_below(elev, ~bed[0], bed[-1])
    first = np.argmax(below, axis=0)
    cols = np.arange(sub.shape[1])
    # sub-pixel: crossing of G_b between the last "above" row and the first "below" row
    a = sub[np.clip(first - 1, 0, None), cols]
    b = sub[first, cols]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(a != b, (a - grey_level) / (a - b), 0.5)
    rows = first - 1 + np.clip(frac, 0.0, 1.0)
    ok = below.any(axis=0) & (first > 0)
    rows = np.where(ok, rows + r0, np.nan)
    # pockets narrower than two beads are gaps between surface beads, not the bed surface
    if ok.sum() > 2:
        width = 2 * d_s_px if object_px is None else max(2 * d_s_px, 2 * object_px)
        size = min(int(width) | 1, rows.size)
        rows = np.where(
            ok, ndimage.median_filter(bridge_gaps(rows), size=size, mode="nearest"), np.nan
        )
    return rows


def bed_search_top(
    water_rows: np.ndarray, water_rows_std: np.ndarray, band_thickness_px: float
) -> int:
    """First row of clear water under the water line, where the bed-line search starts.

    Below the lowest waves (three standard deviations under the mean line, per column) and the
    lower half of the dark surface band.

    Parameters
    ----------
    water_rows, water_rows_std : (N,) ndarray
        Mean water-line row per column and its standard deviation over frames [px].
    band_thickness_px : float
        Thickness of the dark surface band [px] (:class:`SurfaceBand`).
    """
    lowest = np.nanmax(water_rows + 3 * np.nan_to_num(water_rows_std))
    return int(np.ceil(lowest + band_thickness_px)) + 1


def bed_line_spread(
    block_means: Sequence[np.ndarray],
    *,
    grey_level: float,
    top_row: int,
    d_s_px: float,
    bottom_row: int | None = None,
    object_px: float | None = None,
) -> float:
    """Standard deviation over blocks of frames of the mean bed-line row [px].

    Each block's mean image gives its own bed line (:func:`detect_bed_line`); blocks without one
    are left out. NaN with fewer than two lines.
    """
    means = []
    for img in block_means:
        try:
            r = detect_bed_line(
                img,
                grey_level=grey_level,
                top_row=top_row,
                d_s_px=d_s_px,
                bottom_row=bottom_row,
                object_px=object_px,
            )
        except ValueError:
            continue
        if np.isfinite(r).any():
            means.append(float(np.nanmean(r)))
    return float(np.std(means)) if len(means) > 1 else float("nan")


#: the bed-line definitions (``processing.lines.bed_definition``)
BED_DEFINITIONS = ("half-solid-fraction", "enduring-contact")

#: the column statistic of the half-solid-fraction levels (see bed_grey_level_auto)
_HALF_LEVEL_STAT = "mean"

#: smallest water-to-bed difference of the mean log image that is a bed (5 % of the light)
_MIN_LOG_CONTRAST = 0.05


@dataclass(frozen=True)
class BedLine:
    """The bed line of a frame sample (:func:`measure_bed_line`).

    Attributes
    ----------
    rows : (N,) ndarray
        Row per column [px, ROI rows], gaps bridged.
    row_std : float
        Standard deviation over blocks of frames of its mean row [px] (:func:`bed_line_spread`).
    grey_level : float
        G_b used [grey] (for the half-solid-fraction line, the grey level whose log is the
        half-absorbance level).
    auto : dict
        The automatic level's measurements (:func:`bed_grey_level_auto`, in log units for the
        half-solid-fraction line); empty when imposed.
    definition : str
        One of :data:`BED_DEFINITIONS`.
    row_std_columns : float
        Standard deviation of ``rows`` over the columns [px].
    row_sem : float
        Standard error of the mean row [px]: the block spread over sqrt(blocks) and the column
        spread over sqrt(columns / d_s) (a grain wide columns are one value), combined.
    """

    rows: np.ndarray
    row_std: float
    grey_level: float
    auto: dict[str, float]
    definition: str = "enduring-contact"
    row_std_columns: float = float("nan")
    row_sem: float = float("nan")


def measure_bed_line(
    mean_img: np.ndarray,
    std_img: np.ndarray,
    block_means: Sequence[np.ndarray],
    *,
    top_row: int,
    d_s_px: float,
    grey_level: float | None = None,
    occupancy: float = 0.5,
    bottom_row: int | None = None,
    water_row: float | None = None,
    source: str = "recording",
    definition: str = "enduring-contact",
    mean_log_img: np.ndarray | None = None,
    block_log_means: Sequence[np.ndarray] | None = None,
    object_px: float | None = None,
) -> BedLine:
    """Level, bed line and its spread over blocks, from the images of a frame sample.

    Two definitions (``definition``):

    - ``"half-solid-fraction"`` (the toolkit's): the elevation where the time-averaged solid
      fraction seen through the flume width falls to half its bulk value. Light crossing
      transparent beads is attenuated layer by layer, so the log of the transmitted light adds
      up over the beads a ray crosses and its time average is linear in the solid fraction: the
      line is the half-absorbance level between clear water and the settled bed of the mean
      ``ln(grey + 1)`` image (:func:`bed_grey_level_auto` at occupancy 0.5 on that image), found
      by threshold and watershed (:func:`detect_bed_line`) on it.
    - ``"enduring-contact"`` (the thesis' limit): the grey level of the mean image below which
      beads are in enduring contact, automatic at ``occupancy`` or imposed (``grey_level``).

    Parameters
    ----------
    mean_img, std_img : (M, N) ndarray
        Per-pixel mean and standard deviation over the sample (:class:`FrameMoments`).
    block_means : sequence of (M, N) ndarray
        Mean image of each block of frames (:meth:`FrameMoments.block_means`).
    top_row : int
        First row of clear water under the water line (:func:`bed_search_top`).
    d_s_px : float
        Bed-bead diameter [px].
    grey_level : float, optional
        Imposed G_b [grey] (enduring-contact); default :func:`bed_grey_level_auto` at
        ``occupancy``.
    occupancy : float
        Time fraction of bead cover at the bed line (automatic enduring-contact G_b).
    bottom_row : int, optional
        Row of the flume bottom (ROI rows).
    water_row : float, optional
        Mean water-line row (ROI rows), where clear water is looked for from.
    source : str
        Name of the recording in error messages.
    definition : str
        One of :data:`BED_DEFINITIONS`.
    mean_log_img : (M, N) ndarray, optional
        Mean ``ln(grey + 1)`` over the sample (:meth:`FrameMoments.mean_log_image`); required for
        the half-solid-fraction line.
    block_log_means : sequence of (M, N) ndarray, optional
        Its per-block means (:meth:`FrameMoments.block_log_means`).
    object_px : float, optional
        Diameter of the opaque intruder [px]: for the half-solid-fraction line, the columns it
        darkens are not bed (its solid fraction is not the bed's; :func:`detect_bed_line`).

    Returns
    -------
    BedLine

    Raises
    ------
    ValueError
        If there is no bed below the water line, the line is undetermined in most columns, or
        the definition is unknown or lacks its image.
    """
    if definition not in BED_DEFINITIONS:
        raise ValueError(
            f"{source}: bed_definition = {definition!r}; expected one of {list(BED_DEFINITIONS)}"
        )
    half = definition == "half-solid-fraction" and grey_level is None
    if half:
        if mean_log_img is None:
            raise ValueError(
                f"{source}: the half-solid-fraction bed line needs the mean log image "
                "(FrameMoments.mean_log_image)"
            )
        image, blocks = mean_log_img, block_log_means or [mean_log_img]
        auto = bed_grey_level_auto(
            mean_log_img,
            std_img,
            top_row=top_row,
            d_s_px=d_s_px,
            occupancy=0.5,
            bottom_row=bottom_row,
            water_row=water_row,
            min_contrast=_MIN_LOG_CONTRAST,
            image_label="mean log image, ln(grey + 1),",
            level_stat=_HALF_LEVEL_STAT,
        )
        level = auto["grey_level"]
        grey = float(np.exp(level) - 1.0)
    elif grey_level is None:
        image, blocks = mean_img, block_means
        auto = bed_grey_level_auto(
            mean_img,
            std_img,
            top_row=top_row,
            d_s_px=d_s_px,
            occupancy=occupancy,
            bottom_row=bottom_row,
            water_row=water_row,
        )
        level = grey = auto["grey_level"]
    else:
        image, blocks = mean_img, block_means
        auto, level = {}, float(grey_level)
        grey = level
    # the packing leaves a gap above the flume bottom: seed "bed" half a bead above it
    seed_row = None if bottom_row is None else int(bottom_row - 0.5 * d_s_px)
    kw = {"top_row": top_row, "d_s_px": d_s_px, "bottom_row": seed_row}
    if half:
        kw["object_px"] = object_px
    rows = detect_bed_line(image, grey_level=level, **kw)
    if np.isfinite(rows).mean() < 0.5:
        raise ValueError(f"{source}: the bed line is undetermined in most columns")
    spread = bed_line_spread(blocks, grey_level=level, **kw)
    rows = bridge_gaps(rows)
    col_std = float(np.nanstd(rows))
    n_cols = max(1.0, np.isfinite(rows).sum() / max(float(d_s_px), 1.0))
    n_blocks = max(1, len(blocks))
    block_se = spread / np.sqrt(n_blocks) if np.isfinite(spread) else 0.0
    sem = float(np.hypot(block_se, col_std / np.sqrt(n_cols)))
    used = "half-solid-fraction" if half else "enduring-contact"
    return BedLine(rows, spread, float(grey), auto, used, col_std, sem)
