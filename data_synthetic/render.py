"""Image formation of a backlit flume: sprites, compositing, water line, illumination, noise.

The image model (all in linear grey levels, 8-bit scale, before quantisation):

``I = B(x, y) * exp(sum_k log T_k) * (1 - A_opaque)``, then the beads in front of the opaque plane
are composited with a lens term, then the water-line band, the flume bottom, an optical blur and
Gaussian sensor noise are applied.

- ``B`` is the backlight: a smooth illumination gradient, dimmer above the water surface.
- Transparent beads behind the opaque plane act as transmission layers: each multiplies the light
  by ``T(rho) = 1 - a(rho) (1 - g(rho / r))``, with ``a`` the pixel coverage of the disc and ``g``
  the bead's transmission profile (bright interior, dark rim). Multiplication commutes, so overlap
  in depth needs no sorting: the log-transmissions of every bead are summed in one pass.
- Opaque beads (the intruder, black bed beads) block the light: ``I *= 1 - A`` with ``A`` the
  summed exact coverage (exact for touching discs, whose areas are disjoint).
- A transparent bead in front of an opaque object is still seen: it refracts backlight from around
  the object. With coverage ``a``, profile ``g`` and a direct-light share ``kappa``:
  ``I <- I (1 - a + kappa a g) + (1 - kappa) a g B``; over bright background this reduces to the
  transmission law above.

Pixel coverage ``a = clip(r - rho + 1/2, 0, 1)`` (``rho`` the distance from the pixel centre to
the disc centre) is the area-weighted anti-aliasing of the disc edge to first order: it is
symmetric about the true edge, so the intensity-weighted centroid is unbiased and the disc area
is ``pi r^2 + pi/12`` px^2 (0.1 % for r = 10 px). Opaque discs are rendered with the exact centre
every frame; transparent beads use sprites precomputed per size class and sub-pixel phase
(1/``phases`` px).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "bead_profile",
    "coverage",
    "finish",
    "illumination",
    "make_sprites",
    "opaque_coverage",
    "rim_share",
    "splat",
    "splat_sprites",
    "water_band",
]


def coverage(rho: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """Pixel coverage of a disc of ``radius`` [px] at distance ``rho`` [px] of its centre."""
    return np.clip(radius - rho + 0.5, 0.0, 1.0)


def bead_profile(s: np.ndarray, interior: float, rim: float, width: float = 0.15) -> np.ndarray:
    """Transmission ``g`` of a transparent bead at relative radius ``s = rho / r``.

    Bright interior (``interior`` at the centre, a faint lens brightening), a dark rim whose
    minimum ``rim`` spans the outer ``width`` of the radius and fades inward over as much (the
    look of backlit glass beads in water, as in the BeadTracking frames: near its edge a sphere
    refracts the backlight out of the camera's aperture).
    """
    s = np.asarray(s, dtype=float)
    g = interior - (interior - rim) * _rim_weight(s, width)
    return g * (1.0 + 0.02 * np.clip(1.0 - s * s, 0.0, 1.0))


def _rim_weight(s: np.ndarray, width: float) -> np.ndarray:
    """Rim weight of :func:`bead_profile` at relative radius ``s`` (0 interior, 1 rim)."""
    inner = np.maximum(1.0 - width - s, 0.0)
    return np.exp(-((inner / width) ** 2))


def rim_share(width: float) -> float:
    """Area mean over the disc of the rim weight of :func:`bead_profile` (0 interior, 1 rim).

    A bead's mean transmission is then ``interior (1 - E) + rim E`` (to the 1 % of the lens term),
    which lets the interior be solved from a prescribed mean.
    """
    s = np.linspace(0.0, 1.0, 4001)
    return float(np.sum(_rim_weight(s, width) * s) / np.sum(s))


def make_sprites(
    diameters_px: np.ndarray, phases: int, interior: float, rim: float, width: float = 0.15
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Precompute transparent-bead sprites per size class and sub-pixel phase.

    Returns ``(logT, A, G, offsets)``: ``logT``, ``A`` and ``G`` are arrays of shape
    (classes, phases, phases, K) holding the log-transmission, the coverage and the coverage x
    profile at the K pixel offsets ``offsets`` (K, 2) = (dy, dx) from the floor of the centre,
    for a centre whose fractional part is (py / phases, px / phases). Only offsets that some
    phase covers are kept (the disc, not its bounding square), which saves a third of the work.
    """
    d = np.asarray(diameters_px, dtype=float)
    size = int(np.ceil(d.max())) + 3
    half = size // 2
    off = np.arange(size, dtype=float) - half
    frac = np.arange(phases, dtype=float) / phases
    dy = off[None, :, None] - frac[:, None, None]  # (P, S, 1)
    dx = off[None, None, :] - frac[:, None, None]  # (P, 1, S)
    rho = np.sqrt(dy[:, None, :, :] ** 2 + dx[None, :, :, :] ** 2)  # (P, P, S, S)
    used = np.any(coverage(rho, d.max() / 2.0) > 0, axis=(0, 1))  # (S, S)
    jj, ii = np.nonzero(used)
    rho = rho[:, :, jj, ii]  # (P, P, K)
    shape = (len(d), phases, phases, jj.size)
    log_t = np.empty(shape, np.float32)
    cov = np.empty(shape, np.float32)
    cov_g = np.empty(shape, np.float32)
    for c, dc in enumerate(d):
        r = dc / 2.0
        a = coverage(rho, r)
        g = bead_profile(rho / r, interior, rim, width)
        cov[c] = a
        cov_g[c] = a * g
        log_t[c] = np.log(1.0 - a * (1.0 - g))
    offsets = np.column_stack([jj - half, ii - half]).astype(np.int64)
    return log_t, cov, cov_g, offsets


def _phase_index(x: np.ndarray, phases: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel and sub-pixel phase of coordinates ``x`` (rounded to the nearest phase)."""
    q = np.rint(np.asarray(x, dtype=float) * phases).astype(np.int64)
    return np.floor_divide(q, phases), np.mod(q, phases)


def splat(
    shape: tuple[int, int], iy: np.ndarray, ix: np.ndarray, offsets: np.ndarray, values: np.ndarray
) -> np.ndarray:
    """Add ``values`` (N, K) at pixels ``(iy + dy_k, ix + dx_k)`` of a zero float32 image.

    Every pixel must lie inside the image (the caller pads its canvas). ``np.add.at`` does the
    scatter-add of overlapping patches in one vectorised pass.
    """
    h, w = shape
    out = np.zeros(h * w, np.float32)
    if values.shape[0]:
        flat_off = (offsets[:, 0] * w + offsets[:, 1]).astype(np.int32)
        base = (np.asarray(iy) * w + np.asarray(ix)).astype(np.int32)
        idx = (base[:, None] + flat_off[None, :]).ravel()
        np.add.at(out, idx, values.reshape(-1).astype(np.float32, copy=False))
    return out.reshape(shape)


def splat_sprites(
    shape: tuple[int, int],
    x_px: np.ndarray,
    y_px: np.ndarray,
    cls: np.ndarray,
    table: np.ndarray,
    offsets: np.ndarray,
    pad: int,
) -> np.ndarray:
    """Scatter sprites of ``table`` (see :func:`make_sprites`) at frame coordinates
    ``(x_px, y_px)`` onto a canvas with ``pad`` extra pixels on every side."""
    phases = table.shape[1]
    ix, px = _phase_index(np.asarray(x_px) + pad, phases)
    iy, py = _phase_index(np.asarray(y_px) + pad, phases)
    return splat(shape, iy, ix, offsets, table[cls, py, px])


def opaque_coverage(
    shape: tuple[int, int], x_px: np.ndarray, y_px: np.ndarray, d_px: np.ndarray, pad: int
) -> np.ndarray:
    """Summed exact coverage of opaque discs (centres in frame px) on a padded canvas, clipped to 1."""
    x = np.asarray(x_px, float) + pad
    y = np.asarray(y_px, float) + pad
    d = np.asarray(d_px, float)
    if x.size == 0:
        return np.zeros(shape, np.float32)
    out = np.zeros(shape, np.float32)
    # group by diameter so each group shares one patch size
    for dd in np.unique(d):
        sel = d == dd
        size = int(np.ceil(dd)) + 3
        half = size // 2
        ix0 = np.floor(x[sel]).astype(np.int64) - half
        iy0 = np.floor(y[sel]).astype(np.int64) - half
        off = np.arange(size, dtype=float)
        gx = ix0[:, None] + off[None, :] - x[sel][:, None]  # (N, S)
        gy = iy0[:, None] + off[None, :] - y[sel][:, None]
        rho = np.sqrt(gy[:, :, None] ** 2 + gx[:, None, :] ** 2)
        a = coverage(rho, dd / 2.0).astype(np.float32).reshape(len(ix0), -1)
        jj, ii = np.divmod(np.arange(size * size), size)
        out += splat(shape, iy0, ix0, np.column_stack([jj, ii]), a)
    return np.minimum(out, 1.0, out=out)


def water_band(
    rows: np.ndarray, eta: np.ndarray, sigma_up_px: float, sigma_down_px: float, depth: float
) -> np.ndarray:
    """Multiplicative dark band of the water line: darkest (``1 - depth``) at row ``eta`` per column.

    ``rows`` (H, 1) image rows, ``eta`` (W,) water-line row per column. The band is a half-Gaussian
    of width ``sigma_up_px`` above the line (meniscus) and ``sigma_down_px`` below it.
    """
    dy = rows - eta[None, :]
    sig = np.where(dy < 0, sigma_up_px, sigma_down_px)
    return (1.0 - depth * np.exp(-((dy / sig) ** 2))).astype(np.float32)


def illumination(
    shape: tuple[int, int], level: float, gradient: float, direction_rad: float
) -> np.ndarray:
    """Smooth backlight: linear gradient of relative amplitude ``gradient`` plus mild vignetting."""
    h, w = shape
    y = (np.arange(h, dtype=np.float32)[:, None] / max(h - 1, 1)) - 0.5
    x = (np.arange(w, dtype=np.float32)[None, :] / max(w - 1, 1)) - 0.5
    lin = np.cos(direction_rad) * x + np.sin(direction_rad) * y
    vign = x**2 + (y * h / w) ** 2
    return (level * (1.0 + gradient * lin - 0.5 * gradient * vign)).astype(np.float32)


def finish(
    img: np.ndarray,
    blur_sigma_px: float,
    noise_sigma: float,
    rng: np.random.Generator,
    bit_depth: int,
) -> np.ndarray:
    """Optical blur, Gaussian sensor noise and quantisation of a linear 8-bit-scale image."""
    img = np.asarray(img, dtype=np.float32)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    else:
        img = img.copy()
    scale = 257.0 if bit_depth == 16 else 1.0
    if noise_sigma > 0:
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        img += noise * np.float32(noise_sigma)
    if scale != 1.0:
        img *= np.float32(scale)
    top = 65535.0 if bit_depth == 16 else 255.0
    np.rint(img, out=img)
    np.clip(img, 0.0, top, out=img)
    return img.astype(np.uint16 if bit_depth == 16 else np.uint8)
