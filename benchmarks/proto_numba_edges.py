"""Prototype (benchmarks only, not part of the package): the edge search of ``--mode all`` (and
the circle fits) as numba kernels, against the NumPy ones
(:func:`flume.tracking.refine_batch._edge_points_batch`, ``_fit_circle_batch``).

Why: the NumPy edge search costs ~13 ms per pass over the ~21,000 rays of a real frame's ~348
candidates (about twenty array steps, each ~20 ns per ray whatever the ray's length); one loop
per ray that stops at the first crossing reads a few samples of each ray instead. numba is no
dependency of the project: this script decides whether it is worth an optional ``fast`` extra.
Install it into the venv first (``pip install numba``).

The kernel follows the NumPy steps one by one (the same float32 comparisons and sums in the
same order, the median rise width per bead, the two passes) so that the edges are the same to
the last bit; it prints

- CPU ms per pass (min of ``--repeat`` runs) of the NumPy and the numba edge search on the
  candidates of a real frame, and the largest difference of the edge radii and flags;
- the circle fits (Gauss-Newton with outlier rounds, ``_fit_circle_batch``) of a real frame's
  first refinement as a numba loop per point set (sums in ray order, ``sqrt`` of the squares for
  the distances: the same fits to round-off): CPU ms NumPy against numba, largest difference;
- the whole ``--mode all`` detection on the real frames with the numba edge search (then the
  edge search and the fits) patched in
  (the allocator thresholds of :func:`flume.memory.keep_freed_memory` set, as the package does):
  CPU ms per frame against the NumPy one in the same process, the largest centre / diameter
  difference, and the frames/s that CPU time allows on one core.

Run: ``python benchmarks/proto_numba_edges.py [--frames 20] [--repeat 15]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

REAL_DIR = Path("/work/shared/real/beadtracking-2d-flume")

try:
    import numba
    from numba import njit
except ImportError:  # pragma: no cover - the prototype needs it
    numba = None


if numba is not None:

    @njit(cache=True, inline="always", error_model="numpy")
    def _at(prof, r, start, n_seg, i):
        # index-clipped sample i of ray r's search segment (the clipped index tables)
        if i < 0:
            i = 0
        elif i > n_seg - 1:
            i = n_seg - 1
        return prof[r, start + i]

    @njit(cache=True, inline="always", error_model="numpy")
    def _outside(prof, r, start, n_seg, s, m):
        # np.add.reduce over a row of m float32 samples: a plain float32 loop from the first
        # (NumPy's order on these short rows, checked bit for bit)
        tot = _at(prof, r, start, n_seg, s)
        for i in range(1, m):
            tot = np.float32(tot + _at(prof, r, start, n_seg, s + i))
        return np.float32(tot / np.float32(m))

    @njit(cache=True, error_model="numpy")
    def _leave(prof, r, start, n_seg, tau, k_back):
        # refine._leave_opaque on one ray
        k1 = -1
        for i in range(n_seg):
            if prof[r, start + i] > tau:
                k1 = i
                break
        if k1 < 0:
            return 0, False
        kb = min(max(k_back, 0), n_seg)
        if kb == 0 or k1 >= kb - 1:
            return k1, True
        starts, _ = _runs(prof, r, start, kb, tau, -1)
        ended = starts - (1 if prof[r, start + kb - 1] > tau else 0)
        more = False
        for i in range(kb - 1, n_seg):
            if prof[r, start + i] > tau:
                more = True
                break
        skips = ended if more else ended - 1
        if skips > 2:
            skips = 2
        if skips <= 0:
            return k1, True
        # the start of run 1 + skips
        return _runs(prof, r, start, n_seg, tau, skips + 1)[1], True

    @njit(cache=True, error_model="numpy")
    def _runs(prof, r, start, stop, tau, nth):
        # runs of samples above tau in the first ``stop`` samples of ray r's search segment:
        # how many start there, and where the ``nth`` starts (-1: not there, or not asked)
        starts = 0
        prev = False
        for i in range(stop):
            a = prof[r, start + i] > tau
            if a and not prev:
                starts += 1
                if starts == nth:
                    return starts, i
            prev = a
        return starts, -1

    @njit(cache=True, error_model="numpy")
    def _median_of(hist, n, step):
        # refine_batch._masked_median of one row of rise widths (NaN when empty): the widths
        # are whole numbers of samples, so the order statistics come from their histogram
        # ``hist`` (a sort per bead and pass costs more than the rest of the search)
        if n == 0:
            return np.nan
        want_lo, want_hi = (n - 1) // 2, n // 2
        lo = hi = -1
        seen = 0
        for w in range(hist.size):
            seen += hist[w]
            if lo < 0 and seen > want_lo:
                lo = w
            if seen > want_hi:
                hi = w
                break
        if n % 2 == 1:
            return hi * step
        return 0.5 * (lo * step + hi * step)

    @njit(cache=True, error_model="numpy")
    def _edges_kernel(
        prof,
        N,
        dark,
        noise,
        radius_px,
        start,
        n_seg,
        step,
        radii0,
        w0,
        m,
        span,
        k_back,
        k_back0,
        outer0,
        last_off,
        nan_rays,
    ):
        BN = prof.shape[0]
        B = BN // N
        r_edge = np.empty(BN)
        ok = np.zeros(BN, dtype=np.bool_)
        enough = np.zeros(B, dtype=np.bool_)
        k1 = np.empty(BN, dtype=np.int64)
        k0 = np.empty(BN, dtype=np.int64)
        has = np.zeros(BN, dtype=np.bool_)
        k = np.empty(BN, dtype=np.int64)
        usable = np.zeros(BN, dtype=np.bool_)
        rise_ok = np.zeros(BN, dtype=np.bool_)
        width = np.empty(BN)
        iwidth = np.empty(BN, dtype=np.int64)
        hist = np.zeros(2 * span + 2, dtype=np.int64)
        shift = 0
        for b in range(B):
            dk = np.float32(dark[b])
            tau = np.float32(dark[b] + 4.0 * noise[b])
            thr8 = np.float32(8.0 * noise[b])
            for p in range(2):
                for q in range(N):
                    r = b * N + q
                    if p == 0:
                        kk1, hh = _leave(prof, r, start, n_seg, tau, k_back)
                        k1[r] = kk1
                        has[r] = hh
                        k0[r] = max(kk1 - k_back0, 1)
                        kref = kk1
                    else:
                        kref = k[r] + shift
                    out = _outside(prof, r, start, n_seg, kref + w0, m)
                    half = np.float32(np.float32(0.5) * np.float32(dk + out))
                    kc = -1
                    for i in range(k0[r], n_seg):
                        if prof[r, start + i] >= half:
                            kc = i
                            break
                    has2 = kc >= 0
                    kx = kc if kc >= 1 else 1
                    k[r] = kx
                    v0 = prof[r, start + kx - 1]
                    v1 = prof[r, start + kx]
                    frac = np.float32(np.float32(half - v0) / np.float32(v1 - v0))
                    # np.maximum / np.minimum: NaN stays NaN
                    if frac < 0.0:
                        frac = np.float32(0.0)
                    if frac > 1.0:
                        frac = np.float32(1.0)
                    r_edge[r] = radii0 + (np.float64(kx - 1) + np.float64(frac)) * step
                    usable[r] = has[r] and has2
                    # refine_batch._clean_edges_batch
                    rise = np.float32(out - dk)
                    rise_ok[r] = rise > thr8
                    hi = np.float32(dk + np.float32(np.float32(0.75) * rise))
                    lo = np.float32(dk + np.float32(np.float32(0.25) * rise))
                    kf = span
                    for i in range(span):
                        if _at(prof, r, start, n_seg, kx + i) >= hi:
                            kf = i
                            break
                    kb = span
                    for i in range(span):
                        if _at(prof, r, start, n_seg, kx - 1 - i) <= lo:
                            kb = i
                            break
                    iwidth[r] = kf + kb + 1
                    width[r] = (kf + kb + 1) * step
                # the rise widths of the rays usable with a rise: their median limits the width
                hist[:] = 0
                n = 0
                for q in range(N):
                    r = b * N + q
                    if rise_ok[r] and usable[r]:
                        hist[iwidth[r]] += 1
                        n += 1
                lim = np.inf
                if n >= 5:
                    lim = 2.0 * max(_median_of(hist, n, step), step)
                hist[:] = 0
                n = 0
                for q in range(N):
                    r = b * N + q
                    ok[r] = rise_ok[r] and width[r] <= lim and usable[r]
                    if ok[r]:
                        hist[iwidth[r]] += 1
                        n += 1
                if p == 0:
                    enough[b] = n >= 5
                    w_med = _median_of(hist, n, step)
                    if w_med != w_med:
                        w_med = 0.0
                    shift = max(0, np.int64(np.rint((w_med - outer0) / step)))
        for r in range(BN):
            if nan_rays[r]:
                last = min(k[r] + last_off, n_seg - 1)
                first_nan = n_seg
                for i in range(n_seg):
                    if prof[r, start + i] != prof[r, start + i]:
                        first_nan = i
                        break
                if not first_nan > last:
                    ok[r] = False
            e = r_edge[r]
            if not (np.isfinite(e) and abs(e - radius_px) < 0.3 * radius_px):
                ok[r] = False
        return r_edge, ok, enough


if numba is not None:

    @njit(cache=True, error_model="numpy")
    def _median_masked(v, m):
        # refine_batch._masked_median of one row
        vals = v[m]
        n = vals.size
        if n == 0:
            return np.nan
        srt = np.sort(vals)
        hi = srt[n // 2]
        if n % 2 == 1:
            return hi
        return 0.5 * (srt[(n - 1) // 2] + hi)

    @njit(cache=True, error_model="numpy")
    def _gauss_newton_one(z, w, c, r, wp2, r_prior, steps):
        # refine_batch._gauss_newton on one point set: (c, r, singular)
        N = z.size
        n = 0.0
        for q in range(N):
            n += w[q]
        for _ in range(steps):
            s1 = 0j
            s2 = 0j
            sd = 0j
            sdd = 0.0
            for q in range(N):
                t = z[q] - c
                d = max(np.sqrt(t.real * t.real + t.imag * t.imag), 1e-9)
                t = t / d
                d -= r
                tw = t * w[q]
                s1 += tw
                s2 += tw * t
                sd += tw * d
                sdd += w[q] * d
            a = 0.5 * (n + s2.real)
            b_ = 0.5 * s2.imag
            cc = s1.real
            e = 0.5 * (n - s2.real)
            f = s1.imag
            i = n + wp2
            u, v, wr = sd.real, sd.imag, sdd - wp2 * (r - r_prior)
            q0 = e * i - f * f
            q1 = cc * f - b_ * i
            q2 = b_ * f - cc * e
            det = a * q0 + b_ * q1 + cc * q2
            if not (abs(det) > 1e-12 * max(abs(a * e * i), 1e-300)):
                return c, r, True
            d0 = (q0 * u + q1 * v + q2 * wr) / det
            d1 = (q1 * u + (a * i - cc * cc) * v + (b_ * cc - a * f) * wr) / det
            d2 = (q2 * u + (b_ * cc - a * f) * v + (a * e - b_ * b_) * wr) / det
            c = c + (d0 + 1j * d1)
            r = r + d2
            if max(max(abs(d0), abs(d1)), abs(d2)) < 1e-3:
                break
        return c, r, False

    @njit(cache=True, error_model="numpy")
    def _fit_kernel(z, m, c0, r_prior, r_sigma, rounds):
        # refine_batch._fit_circle_batch, one point set at a time (sums in ray order: the same
        # fits to round-off, not bit for bit, NumPy's sums being pairwise)
        B, N = z.shape
        X = np.empty(B)
        Y = np.empty(B)
        Rr = np.empty(B)
        S = np.empty(B)
        NN = np.empty(B, dtype=np.int64)
        SP = np.empty(B)
        F = np.zeros(B, dtype=np.bool_)
        res = np.empty(N)
        w = np.empty(N)
        for b in range(B):
            c = c0[b]
            r = r_prior
            keep = m[b].copy()
            sigma_e = 0.3
            fine = np.count_nonzero(m[b]) >= 5
            active = fine
            for rnd in range(rounds):
                if not active:
                    break
                for q in range(N):
                    w[q] = 1.0 if keep[q] else 0.0
                wp2 = (sigma_e / r_sigma) ** 2
                c, r, sing = _gauss_newton_one(z[b], w, c, r, wp2, r_prior, 6)
                if sing:
                    fine = False
                n_in = 0
                ss = 0.0
                for q in range(N):
                    t = z[b, q] - c
                    res[q] = np.sqrt(t.real * t.real + t.imag * t.imag) - r
                    if keep[q]:
                        n_in += 1
                        ss += res[q] * res[q]
                if n_in < 5:
                    fine = False
                    break
                sigma_e = max(np.sqrt(ss / max(n_in - 3, 1)), 0.02)
                if rnd == rounds - 1:
                    break
                med = _median_masked(res, keep)
                mad = 1.4826 * _median_masked(np.abs(res - med), keep)
                tol = max(3.0 * mad, 0.5)
                n_new = 0
                same = True
                new_keep = np.empty(N, dtype=np.bool_)
                for q in range(N):
                    new_keep[q] = abs(res[q]) < tol and m[b, q]
                    n_new += new_keep[q]
                    same &= new_keep[q] == keep[q]
                if n_new < 5 or same:
                    break
                keep = new_keep
            n = 0.0
            s1 = 0j
            s2 = 0j
            for q in range(N):
                if keep[q]:
                    t = z[b, q] - c
                    t = t / max(abs(t), 1e-300)
                    n += 1.0
                    s1 += t
                    s2 += t * t
            a, b_, cc = 0.5 * (n + s2.real), 0.5 * s2.imag, s1.real
            e, f = 0.5 * (n - s2.real), s1.imag
            i = n + (sigma_e / r_sigma) ** 2
            det = a * (e * i - f * f) + b_ * (cc * f - b_ * i) + cc * (b_ * f - cc * e)
            fine = fine and det > 0
            if not det > 0:
                det = 1.0
            var_x = sigma_e**2 * (e * i - f * f) / det
            var_y = sigma_e**2 * (a * i - cc * cc) / det
            X[b] = c.real
            Y[b] = c.imag
            Rr[b] = r
            S[b] = np.sqrt(max(0.5 * (var_x + var_y), 0.0))
            NN[b] = np.int64(n)
            SP[b] = np.hypot(cc, f) / max(n, 1.0)
            F[b] = fine
        return X, Y, Rr, S, NN, SP, F


def fit_circle_numba(z, m, c0, r_prior, r_sigma, rounds=3):
    """:func:`flume.tracking.refine_batch._fit_circle_batch` (same arguments and results) by
    the numba kernel."""
    z = np.ascontiguousarray(z, dtype=complex)
    m = np.ascontiguousarray(m, dtype=bool)
    c0 = np.ascontiguousarray(c0, dtype=complex)
    out = _fit_kernel(z, m, c0, float(r_prior), float(r_sigma), rounds)
    return dict(zip(("x", "y", "r", "sigma", "n", "spread", "fine"), out))


def edge_points_numba(prof, rays, dark, noise, radius_px, B, nan_rays=None):
    """:func:`flume.tracking.refine_batch._edge_points_batch` (same arguments and results) by
    the numba kernel."""
    tb = rays.tables
    step = tb.step
    if nan_rays is None:
        nan_rays = np.zeros(prof.shape[0], dtype=bool)
    k_back = int(np.searchsorted(tb.radii, radius_px - 2.0))
    return _edges_kernel(
        prof,
        rays.n_rays,
        np.ascontiguousarray(dark, dtype=float),
        np.ascontiguousarray(noise, dtype=float),
        float(radius_px),
        int(tb.start),
        int(tb.n_seg),
        float(step),
        float(tb.radii[0]),
        int(tb.outer_win[0, 0]),
        int(tb.n_outer),
        int(tb.span),
        k_back,
        round(1.5 / step),
        float(tb.outer_px[0]),
        max(2, round(tb.outer_px[1] / step)),
        nan_rays,
    )


def _frame_inputs(frame_path):
    """A real frame's candidates and the inputs of one edge search over them (first pass)."""
    import cv2

    from flume.tracking.candidates import disc_peaks, estimate_levels
    from flume.tracking.refine import RayGeometry
    from flume.tracking.refine_frame import _interior_levels, _profiles

    img = cv2.imread(str(frame_path), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    d = 6.0 / 0.2056
    levels = estimate_levels(img, diameter_px=d)
    dist = cv2.distanceTransform(
        (img < levels.threshold).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )
    peaks = disc_peaks(dist, 0.55 * d / 2, 0.6 * d)
    rays = RayGeometry.for_radius(d / 2)
    x, y = peaks[:, 1].astype(float), peaks[:, 0].astype(float)
    H, W = img.shape
    N = rays.n_rays
    r_max = float(rays.radii[-1])
    prof = _profiles(img, x, y, rays)
    B = x.size
    inside = (r_max <= x) & (x <= W - 1 - r_max) & (r_max <= y) & (y <= H - 1 - r_max)
    inner = prof.reshape(B, N, -1)[:, :, : rays.tables.n_inner].reshape(B, -1)
    dark, noise, _ = _interior_levels(inner, inside)
    return prof, rays, dark, noise, rays.radius_px, B, np.repeat(~inside, N)


def _cpu_min(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        c0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - c0)
    return 1e3 * best


def per_pass(repeat: int) -> dict:
    from flume.tracking.refine_batch import _edge_points_batch

    files = sorted(REAL_DIR.glob("BaumerBim*.tif"))
    out = {"load_avg_1min": os.getloadavg()[0]}
    worst_r = 0.0
    same_ok = True
    for f in files[:3]:
        args = _frame_inputs(f)
        a = _edge_points_batch(*args[:-1], nan_rays=args[-1])
        b = edge_points_numba(*args[:-1], nan_rays=args[-1])
        same_ok &= bool((a[1] == b[1]).all() and (a[2] == b[2]).all())
        m = a[1]
        worst_r = max(worst_r, float(np.abs(a[0][m] - b[0][m]).max()))
        # every ray, valid or not: the radii equal where finite (NaN where NaN)
        same_ok &= bool(np.array_equal(a[0], b[0], equal_nan=True))
    args = _frame_inputs(files[0])
    out["rays"] = args[0].shape[0]
    out["samples_per_ray"] = args[0].shape[1]
    out["numpy_ms_per_pass"] = _cpu_min(
        lambda: _edge_points_batch(*args[:-1], nan_rays=args[-1]), repeat
    )
    out["numba_ms_per_pass"] = _cpu_min(
        lambda: edge_points_numba(*args[:-1], nan_rays=args[-1]), repeat
    )
    out["numpy/numba"] = out["numpy_ms_per_pass"] / out["numba_ms_per_pass"]
    out["edges_bit_identical_3_frames"] = same_ok
    out["max_edge_diff_px"] = worst_r
    out["load_avg_1min_after"] = os.getloadavg()[0]
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def fits_per_frame(repeat: int) -> dict:
    """The circle fits of one frame's refinement (every call of ``_fit_circle_batch`` that
    ``refine_frame`` makes on frame 0's candidates, recorded, then replayed): CPU ms per frame
    NumPy against numba, and the largest difference of the fitted centres."""
    import cv2

    import flume.tracking.refine_frame as rf
    from flume.tracking.candidates import disc_peaks, estimate_levels
    from flume.tracking.refine import RayGeometry

    img = cv2.imread(str(sorted(REAL_DIR.glob("BaumerBim*.tif"))[0]), 0).astype(np.float32)
    d = 6.0 / 0.2056
    levels = estimate_levels(img, diameter_px=d)
    dist = cv2.distanceTransform(
        (img < levels.threshold).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )
    peaks = disc_peaks(dist, 0.55 * d / 2, 0.6 * d)
    calls = []
    numpy_fit = rf._fit_circle_batch

    def record(*args, **kw):
        calls.append((args, kw))
        return numpy_fit(*args, **kw)

    rf._fit_circle_batch = record
    try:
        rf.refine_frame(
            img,
            peaks[:, 1] * 1.0,
            peaks[:, 0] * 1.0,
            rays=RayGeometry.for_radius(d / 2),
            levels=levels,
            radius_prior_px=d / 2,
            radius_prior_sigma=0.1,
        )
    finally:
        rf._fit_circle_batch = numpy_fit
    out = {"load_avg_1min": os.getloadavg()[0], "calls": len(calls)}
    out["sets"] = sum(a[0].shape[0] for a, _ in calls)
    worst = 0.0
    same_fine = True
    for args, kw in calls:
        a, b = numpy_fit(*args, **kw), fit_circle_numba(*args, **kw)
        same_fine &= bool((a["fine"] == b["fine"]).all() and (a["n"] == b["n"]).all())
        f = a["fine"]
        worst = max(worst, float(np.abs(np.hypot(a["x"] - b["x"], a["y"] - b["y"])[f]).max()))
    out["same_fine_and_n"] = same_fine
    out["max_centre_diff_px"] = worst
    for name, fn in (("numpy", numpy_fit), ("numba", fit_circle_numba)):
        out[f"{name}_ms_per_2_passes"] = _cpu_min(
            lambda fn=fn: [fn(*a, **k) for a, k in calls], repeat
        )
    out["numpy/numba"] = out["numpy_ms_per_2_passes"] / out["numba_ms_per_2_passes"]
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def whole_detection(n_frames: int, rounds: int = 3) -> dict:
    """``--mode all`` detection on the real frames with the NumPy edge search, then with the
    numba one patched into :mod:`flume.tracking.refine_frame` (same process, same frames)."""
    import cv2

    import flume.tracking.refine_frame as rf
    from flume.io import ArrayRecording
    from flume.tracking.every_bead import detect_all

    files = sorted(REAL_DIR.glob("BaumerBim*.tif"))[:n_frames]
    frames = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files])
    d = 6.0 / 0.2056
    base = cv2.imread(str(REAL_DIR / "sequence_base_mask.tif"), cv2.IMREAD_GRAYSCALE)
    base_top = int(np.argmax((base > 0).any(axis=1))) if base is not None else None

    def detect():
        detect_all(ArrayRecording(frames[:1]), diameter_px=d, max_row=base_top, progress=False)
        c0, t0 = time.process_time(), time.perf_counter()
        det = detect_all(ArrayRecording(frames), diameter_px=d, max_row=base_top, progress=False)
        cpu = 1e3 * (time.process_time() - c0) / len(frames)
        return det, cpu, len(frames) / (time.perf_counter() - t0)

    out = {"load_avg_1min": os.getloadavg()[0], "frames": len(frames), "rounds": rounds}
    numpy_edges, numpy_fit = rf._edge_points_batch, rf._fit_circle_batch
    variants = {
        "numpy": (numpy_edges, numpy_fit),
        "numba": (edge_points_numba, numpy_fit),
        "numba_edges_fits": (edge_points_numba, fit_circle_numba),
    }
    cpu = {k: [] for k in variants}
    fps = {k: [] for k in variants}
    dets = {}
    # alternated rounds, the least CPU of each: the load of the shared machine comes and goes
    for _ in range(rounds):
        for k, (edges, fit) in variants.items():
            rf._edge_points_batch, rf._fit_circle_batch = edges, fit
            try:
                dets[k], c, f = detect()
            finally:
                rf._edge_points_batch, rf._fit_circle_batch = numpy_edges, numpy_fit
            cpu[k].append(c)
            fps[k].append(f)
    a, b = dets["numpy"], dets["numba"]
    for k in cpu:
        out[f"{k}_cpu_ms_per_frame"] = min(cpu[k])
        out[f"{k}_cpu_ms_per_frame_all"] = [round(v, 1) for v in cpu[k]]
        out[f"{k}_fps_wall_best"] = max(fps[k])
    c = dets["numba_edges_fits"]
    if len(c) == len(a) and (c["frame"].values == a["frame"].values).all():
        out["edges_fits_max_centre_diff_px"] = float(
            np.hypot(a["x_px"] - c["x_px"], a["y_px"] - c["y_px"]).max()
        )
        out["edges_fits_same_flags"] = bool((a["reliable"].values == c["reliable"].values).all())
    else:
        out["edges_fits_same_rows"] = False
    out["numpy/numba_cpu"] = out["numpy_cpu_ms_per_frame"] / out["numba_cpu_ms_per_frame"]
    out["numba_fps_one_core_from_cpu"] = 1e3 / out["numba_cpu_ms_per_frame"]
    out["same_rows"] = len(a) == len(b) and bool((a["frame"].values == b["frame"].values).all())
    if out["same_rows"]:
        out["max_centre_diff_px"] = float(
            np.hypot(a["x_px"] - b["x_px"], a["y_px"] - b["y_px"]).max()
        )
        out["max_diameter_diff_px"] = float((a["diameter_px"] - b["diameter_px"]).abs().max())
        out["same_flags"] = bool((a["reliable"].values == b["reliable"].values).all())
    out["load_avg_1min_after"] = os.getloadavg()[0]
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the whole detection")
    ap.add_argument("--no-detection", action="store_true", help="only the per-pass timing")
    a = ap.parse_args(argv)
    if numba is None:
        print("numba is not installed: pip install numba")
        return 1
    from flume.memory import keep_freed_memory

    keep_freed_memory()  # as the detection sets it, for the per-pass timings too
    print("edge search, one pass over a real frame's candidates:", per_pass(a.repeat))
    print("circle fits of a real frame's first refinement:", fits_per_frame(a.repeat))
    if not a.no_detection:
        print("whole --mode all detection, real frames:", whole_detection(a.frames, a.rounds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
