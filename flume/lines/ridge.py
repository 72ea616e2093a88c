"""The watershed that splits a ridge image into the sides above and below it
(:func:`watershed_below`), for a stack of images at once: the water line
(:mod:`flume.lines.waterline`) and the bed line (:mod:`flume.lines.bedline`) use it.
"""

from __future__ import annotations

import cv2
import numpy as np
from skimage.segmentation import watershed

__all__ = ["stack_rows", "watershed_below"]

#: levels, as fractions of an image's typical crest height, below which the watershed's labels
#: are known before flooding (:func:`watershed_below`). Any levels give the same labels; these
#: leave the fewest pixels to flood on the synthetic presets and the real frames (a third of the
#: ridge's pixels)
_LEVELS = (0.6, 0.8, 0.95)


def stack_rows(a: np.ndarray, sep: int, fill: int) -> np.ndarray:
    """Frames ``(B, h, w)`` as one uint8 image of ``B * (h + sep)`` rows, ``sep`` rows of ``fill``
    after each: an OpenCV filter reaching at most ``sep`` rows then sees, past a frame's edge,
    what its border rule would give (see :func:`flume.lines.waterline._opaque_bead_masks`)."""
    b, h, w = a.shape
    out = np.full((b, h + sep, w), fill, np.uint8)
    out[:, :h] = a
    return out


def watershed_below(
    elev: np.ndarray, top: np.ndarray, bottom: np.ndarray, ignore: np.ndarray | None = None
) -> np.ndarray:
    """The "below" side of a watershed of ``elev >= 0`` seeded at the top row (pixels ``top``,
    label 1) and the bottom row (pixels ``bottom``, label 2), masked by ``ignore``.

    Same result as ``skimage.segmentation.watershed(elev, markers, mask=~ignore) == 2`` but only
    part of the image is flooded. The watershed floods every pixel below a level t before any
    pixel at or above it, so a connected component (4-connectivity, as the watershed's) of the
    pixels below t that holds seeds of one side only is all labelled by that side. That labels
    here, first, the zero-elevation plateaus (t = 0+); then, within the rest and the one-pixel
    ring of labelled pixels around it (the seeds of the watershed there, which no longer join
    the two sides through the ridge's low points), the components below a few higher levels
    (``_LEVELS``, fractions of the image's typical crest height), from the highest down, a
    lower one only within the components of the one above that both sides reach. Only what is
    left (the crest of the ridge, about four pixels per column on the flume frames, and whatever
    both sides reach) and its ring go through the watershed, cropped to its rows. Ties between
    equal elevations may be broken in another order (flooding age), nothing else.

    A stack of images (n, M, N), with seeds (n, N), is done in one pass: the images are laid one
    under the other with an empty row between them, which no component and no flooding crosses.

    Parameters
    ----------
    elev : (M, N) or (n, M, N) float ndarray
        Elevation, >= 0 (0: the plateaus on either side of the line).
    top, bottom : (N,) or (n, N) bool ndarray
        Seed pixels of the first ("above") and the last ("below") row.
    ignore : (M, N) or (n, M, N) bool ndarray, optional
        Pixels outside the watershed's mask.

    Returns
    -------
    (M, N) or (n, M, N) bool ndarray
        The pixels labelled "below".
    """
    if np.ndim(elev) == 2:
        ign = None if ignore is None else np.asarray(ignore)[None]
        return watershed_below(elev[None], np.asarray(top)[None], np.asarray(bottom)[None], ign)[0]
    n, h, w = elev.shape
    free = elev == 0
    if ignore is not None:
        free &= ~ignore
    st = stack_rows(free.view(np.uint8), 1, 0)
    n_cc, cc = cv2.connectedComponents(st.reshape(-1, w), connectivity=4)
    cc = cc.reshape(n, h + 1, w)[:, :h]
    side = np.zeros(n_cc, np.int32)
    side[cc[:, 0][top]] |= 1
    side[cc[:, -1][bottom]] |= 2
    side[0] = 0  # component 0: the pixels above level 0 and the ignored ones
    side[side == 3] = 0  # a plateau reached from both sides: the watershed splits it
    pre = side.take(cc)  # take: faster than fancy indexing, the same values
    pre[:, 0][top] = 1
    pre[:, -1][bottom] = 2
    todo = pre == 0
    if ignore is not None:
        todo &= ~ignore
    out = pre == 2
    if not todo.any():
        return out
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    st = stack_rows(todo.view(np.uint8), 1, 0)
    region = cv2.dilate(st.reshape(-1, w), cross).reshape(n, h + 1, w)[:, :h].view(bool)
    if ignore is not None:
        region &= ~ignore
    # the rows each image's region spans, one image under the other, then one separator row
    spans = region.any(axis=2)
    used = np.flatnonzero(spans.any(axis=1))
    first = np.argmax(spans[used], axis=1)
    last = h - 1 - np.argmax(spans[used, ::-1], axis=1)
    counts = last - first + 2
    rows = np.repeat(used * h + first - np.cumsum(counts) + counts, counts) + np.arange(
        counts.sum()
    )
    sep = np.zeros(rows.size, bool)
    sep[np.cumsum(counts) - 1] = True
    rows = np.minimum(rows, n * h - 1)  # the last separator: any row, masked
    reg = region.reshape(n * h, w)[rows]
    reg[sep] = False
    e = elev.reshape(n * h, w)[rows]
    lab = np.where(reg, pre.reshape(n * h, w)[rows], 0)
    crest = np.median(elev.max(axis=1)[used], axis=1)  # per image: the typical ridge height
    crest_of_row = np.repeat(crest.astype(elev.dtype), counts)[:, None]
    # from the highest level down: a lower level only within the components of the one above
    # that both sides reach (its other components are labelled whole already)
    pending = reg.copy()
    for frac in sorted(_LEVELS, reverse=True):
        low = e < np.asarray(frac, elev.dtype) * crest_of_row
        low &= pending
        n_cc, cc = cv2.connectedComponents(low.view(np.uint8), connectivity=4)
        side = np.zeros(n_cc, np.int32)
        side[cc[lab == 1]] |= 1
        side[cc[lab == 2]] |= 2
        side[0] = 0
        merged = side == 3
        side[merged] = 0
        new = side.take(cc)
        np.copyto(lab, new, where=new > 0)
        if not merged.any():
            break
        pending = merged.take(cc)
    reg &= cv2.dilate((reg & (lab == 0)).view(np.uint8), cross).view(bool)
    # the watershed on what is left and its ring (separator rows are never next to it), on its
    # rows only: a run of rows without any is one unflooded row, as good a barrier as the run
    filled = reg.any(axis=1)
    take = filled | np.concatenate([[False], filled[:-1]])
    sub = watershed(e[take], np.where(reg[take], lab[take], 0), mask=reg[take])
    below = lab == 2
    below[take] = np.where(reg[take], sub == 2, below[take])
    keep = ~sep
    flat = out.reshape(n * h, w)
    flat[rows[keep]] = np.where(reg[keep] | (lab[keep] > 0), below[keep], flat[rows[keep]])
    return out
