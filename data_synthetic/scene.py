"""A synthetic scene: bead population, exact kinematics, frames on demand and ground truth.

What the truth means
--------------------
Coordinates follow ``docs/architecture.md``: ``x_px`` column, ``y_px`` row (downward), origin at
the centre of the top-left pixel of the full frame (pixel ``(r, c)`` covers
``[c - 1/2, c + 1/2) x [r - 1/2, r + 1/2)``). ``x_mm`` is streamwise from the upstream edge
(``x_px * mm_per_px``, or ``(width - 1 - x_px) * mm_per_px`` for right-to-left flow); ``z_mm`` is
upward from the flume bottom when it is inside the frame (then ``bottom_row`` is in
``experiment.toml``), otherwise from the bed line; ``depth_mm = h_b - z`` is positive into the bed.
These are the conventions of ``flume.calibration.Calibration``, so a perfect pipeline reproduces
the truth tables column for column. ``t_s = frame / fps``.

- **Velocity profile** (``truth_profile``): ``u = u_b exp(-depth / lambda)`` in the bed
  (depth >= 0) and its tangent continuation ``u = u_b (1 - depth / lambda)`` in the saltating
  layer above the bed line; ``lambda = lambda_ds * d_s``.
- **Beads** are advected exactly: a bead whose centre is at depth ``D`` keeps its row and moves
  streamwise at ``u(D)``: ``x(i) = x(0) + s u(D) i * 1000 / (fps * mm_per_px)`` px (``s = +1`` for
  left-to-right flow, -1 otherwise), wrapped periodically over ``[-margin, width + margin)`` so a
  bead leaving downstream re-enters upstream unseen. Deep beads keep moving, exponentially slowly
  (transparent beads are drawn at 1/``subpixel_phases`` px, so over many frames their mean
  displacement is exact; opaque ones at their exact position). ``Scene.positions(i)`` lists them.
- **The intruder** (opaque, diameter ``d_l``, bead id 0) starts at ``start_depth_ds * d_s`` below
  the bed line and ``start_x_frac`` of the width from the upstream edge; it waits ``plateau_s``
  at that depth while advected at ``u(D)`` (or ``intruder_u_m_s``), then rises with
  ``dz/dx = tan_alpha`` while still advected, and stops rising at the bed line (D = 0), after which
  it moves at ``u(0) = u_b``. With ``u = u_b exp(-D / lambda)`` the rise is analytic:
  ``exp(D / lambda) = exp(D_0 / lambda) - k t'`` with ``k = tan_alpha u_b / lambda`` and ``t'`` the
  time since the end of the plateau (``stage`` column: plateau, rise, surface). It may leave the
  frame; it does not wrap. It sits against the front wall (nothing in front of it) unless
  ``intruder_wall_gap_mm >= d_s``, in which case the beads of the layers that fit in the gap are
  drawn in front of it.
- **visible_fraction** is geometric: the share of a disc's area that is inside the frame (edges at
  ``-1/2`` and ``width - 1/2``; each edge analytic, corners as the product) and not covered by a
  bead in front of it (sampled on a grid of points in the disc).
- **Water line**: ``water_line_rows(i)[c]`` is the row of the darkest point of the (blurred)
  water-line band in column ``c`` of frame ``i``: a sum of ``n_waves`` sinusoids travelling
  downstream about ``water_row_px``. **Bed line**: the row ``bed_row`` of z = h_b, the mean top of
  the bed packing (bead tops scatter by ``bed_roughness_ds * d_s`` about it) and the origin of the
  velocity profile. The bed line *by its definition*, the elevation where the time-averaged solid
  fraction seen through the flume width falls to half its bulk value, is computed from the
  packing (``half_solid_fraction``) and written beside it. ``bottom_row`` is the flume bottom
  (z = 0), dark below.
- **Frames** are deterministic for a seed and random-access: ``frame(i)`` is the same whether
  frames are rendered in order or not.
"""

from __future__ import annotations

import logging
import math
import threading
from functools import cached_property

import cv2
import numpy as np
import pandas as pd

from . import render
from .params import SceneParams
from .population import pack_layer
from .truth import SceneTruth

__all__ = ["Scene"]

log = logging.getLogger(__name__)

_N_CLASSES = 5  # transparent-bead size classes (sprites are precomputed per class)
_BOTTOM_TRANSMISSION = 0.08  # the flume base in the BeadTracking frames is nearly black
_FIXED_SCALE = 2.0**-22  # fixed-point unit of the summed log-transmission


class Scene(SceneTruth):
    """Bead population, kinematics and renderer of one synthetic recording.

    Parameters
    ----------
    params : SceneParams
        The scene definition; :func:`data_synthetic.preset` gives the thesis configurations.

    Notes
    -----
    Construction packs the bed (a fraction of a second to a few seconds) and precomputes the
    sprites; :meth:`frame` is then random-access and deterministic for a given seed.
    """

    def __init__(self, params: SceneParams) -> None:
        if not isinstance(params, SceneParams):
            raise TypeError(f"Scene(params): expected SceneParams, got {type(params).__name__}")
        self.params = p = params
        self._rng = np.random.default_rng([p.seed, 1])
        self._geometry()
        self._sprites()
        self._waves()
        self._populate()
        self._static_maps()

    # ------------------------------------------------------------------ construction
    def _geometry(self) -> None:
        p = self.params
        self.H, self.W = int(p.height_px), int(p.width_px)
        self.bed_row = p.bed_row_px
        self.bottom_row = p.bottom_row_px
        self.origin_row = p.origin_row_px
        self.px_per_frame_per_m_s = 1000.0 / (p.mm_per_px * p.fps)
        d_opq = p.opaque_diameter_mm / p.mm_per_px if p.opaque_fraction > 0 else 0.0
        self.d_opq_px = d_opq
        spread = p.d_s_spread
        steps = np.linspace(-1.5, 1.5, _N_CLASSES) if spread > 0 else np.zeros(1)
        self.class_d_px = p.d_s_px * (1.0 + spread * steps)
        d_max = max(self.class_d_px.max(), d_opq)
        self.margin = math.ceil(d_max / 2) + 2  # wrap margin beyond the frame edges
        self.period = self.W + 2 * self.margin
        big = max(d_max, p.d_l_px) + 3
        self.pad = math.ceil(big) + self.margin + 2  # canvas padding
        self.canvas = (self.H + 2 * self.pad, self.W + 2 * self.pad)
        self.n_layers = p.layers
        w = p.flume_width_mm
        if self.n_layers == 1:
            self.layer_y_mm = np.array([w / 2.0])
        else:
            self.layer_y_mm = p.d_s_mm / 2 + np.arange(self.n_layers) * (w - p.d_s_mm) / (
                self.n_layers - 1
            )
        self.intruder_y_mm = p.intruder_wall_gap_mm + p.d_l_mm / 2.0
        tol = 1e-9 + 0.5 * p.d_s_spread * p.d_s_mm
        self.front_layers = (
            np.flatnonzero(self.layer_y_mm + p.d_s_mm / 2 <= p.intruder_wall_gap_mm + tol)
            if p.intruder
            else np.zeros(0, int)
        )

    def _sprites(self) -> None:
        p = self.params
        interior, rim = self.bead_levels = self._bead_levels()
        self.log_t, self.cov, self.cov_g, self.sprite_offsets = render.make_sprites(
            self.class_d_px, p.subpixel_phases, interior, rim, p.bead_rim_width
        )
        self._log_t_fixed = np.rint(self.log_t / _FIXED_SCALE).astype(np.int32)
        off = self.sprite_offsets
        self._flat_off = (off[:, 0] * self.canvas[1] + off[:, 1]).astype(np.int32)

    def _bead_levels(self) -> tuple[float, float]:
        """Interior and rim transmission of a bed bead.

        Light crossing the flume meets ``n_layers`` layers of beads and the transmissions
        multiply, so the bed's mean transmission is ``T_layer ** n_layers`` (a W/d_s = 7.5 bed is
        much darker than a W/d_s = 3 one). With ``layer_transmission`` (or
        ``bed_mean_transmission``) set, the interior is solved so that one layer, at its area
        fraction, passes ``T_layer`` on average: ``T_layer = 1 - phi (1 - g_mean)`` with
        ``g_mean = interior (1 - E) + rim E`` (``E``: the rim's area share). The interior is
        capped at 1 (a weak lens: glass in water); beyond, the rim is lightened.
        """
        p = self.params
        t_layer = p.layer_mean_transmission
        interior, rim = p.bead_interior_transmission, p.bead_rim_transmission
        phi = p.bed_area_fraction
        if t_layer is None or phi <= 0:
            return interior, rim
        g_mean = 1.0 - (1.0 - t_layer) / phi
        e = render.rim_share(p.bead_rim_width)
        interior = (g_mean - rim * e) / (1.0 - e)
        if interior > 1.0:
            interior = 1.0
            rim = min(1.0, (g_mean - (1.0 - e)) / e)
            log.info("scene %s: bed too bright for its rims; rim lightened to %.2f", p.name, rim)
        if interior < rim:
            interior = rim = max(g_mean, 0.0)
        return float(interior), float(rim)

    def _populate(self) -> None:
        p, rng = self.params, self._rng
        r_s = p.d_s_px / 2
        floor_row = min(self.bottom_row, self.H + self.margin)
        rough = p.bed_roughness_ds * p.d_s_px
        amp_px = sum(p.wave_amplitude_mm * 0.7**k for k in range(p.n_waves)) / p.mm_per_px
        # saltating beads stay below the lowest wave trough and its dark band
        salt_top = p.water_row_px + amp_px + 3 * self.sigma_dn + 2
        mean_area_t = np.pi * r_s**2
        mean_area_o = np.pi * (self.d_opq_px / 2) ** 2
        mean_area = (1 - p.opaque_fraction) * mean_area_t + p.opaque_fraction * mean_area_o
        i0 = self._intruder_path(np.array([0]))
        obstacles = (
            np.array([[i0[0][0], i0[1][0], p.d_l_px]])
            if (p.intruder and self.n_layers == 1)
            else None
        )
        cols = {k: [] for k in ("x0", "y", "d", "cls", "opaque", "layer", "salt")}
        for k in range(self.n_layers):
            phi = p.front_area_fraction if k in self.front_layers else p.bed_area_fraction
            strip = max(floor_row - self.bed_row, 0.0)
            n_bed = int(rng.poisson(phi * self.period * strip / mean_area)) if phi > 0 else 0
            n_salt = int(rng.poisson(p.saltating_beads_per_m * self.period * p.mm_per_px / 1000))
            if salt_top + p.d_s_px > self.bed_row:  # no room between the water and the bed
                n_salt = 0
            n = n_bed + n_salt
            opaque = rng.random(n) < p.opaque_fraction
            cls = rng.integers(0, len(self.class_d_px), n)
            d = np.where(opaque, self.d_opq_px, self.class_d_px[cls])
            top = self.bed_row + rng.uniform(-rough, rough, n_bed)
            xb, yb = pack_layer(rng, d[:n_bed], self.period, top, floor_row, obstacles)
            hop = rng.exponential(p.saltation_height_ds * p.d_s_px, n_salt)
            ys = np.maximum(self.bed_row - hop - d[n_bed:] / 2, salt_top + d[n_bed:] / 2)
            xs = rng.uniform(0, self.period, n_salt)
            cols["x0"].append(np.concatenate([xb, xs]) - self.margin)
            cols["y"].append(np.concatenate([yb, ys]))
            cols["d"].append(d)
            cols["cls"].append(np.where(opaque, -1, cls))
            cols["opaque"].append(opaque)
            cols["layer"].append(np.full(n, k))
            cols["salt"].append(np.r_[np.zeros(n_bed, bool), np.ones(n_salt, bool)])
        b = {k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}
        self.bx0 = b["x0"].astype(float)
        self.by = b["y"].astype(float)
        self.bd = b["d"].astype(float)
        self.bcls = b["cls"].astype(int)
        self.bopaque = b["opaque"].astype(bool)
        self.blayer = b["layer"].astype(int)
        self.bsalt = b["salt"].astype(bool)
        self.bfront = np.isin(self.blayer, self.front_layers) & ~self.bopaque
        depth_mm = (self.by - self.bed_row) * p.mm_per_px
        self.bv = p.flow_sign * p.velocity_m_s(depth_mm) * self.px_per_frame_per_m_s
        # opaque bed beads get ids 1, 2, ... (0 is the intruder)
        self.opaque_idx = np.flatnonzero(self.bopaque)
        # fixed per-bead rendering data of the transparent beads behind the opaque plane
        self.back_idx = np.flatnonzero(~self.bopaque & ~self.bfront)
        self._back_cls = self.bcls[self.back_idx]
        # transverse offset of every bead's layer from the intruder's centre plane [px]
        self._dt_px = (self.layer_y_mm[self.blayer] - self.intruder_y_mm) / p.mm_per_px
        self._acc = None
        self._lock = threading.Lock()  # frame() updates the incremental canvas
        log.debug(
            "scene %s: %d beads (%d opaque) in %d layers",
            p.name,
            len(self.bx0),
            len(self.opaque_idx),
            self.n_layers,
        )

    def _waves(self) -> None:
        p = self.params
        rng = np.random.default_rng([p.seed, 2])
        k = np.arange(p.n_waves)
        self.wave_amp_px = p.wave_amplitude_mm * 0.7**k / p.mm_per_px
        self.wave_len_mm = p.wave_length_mm / 1.65**k
        self.wave_speed_mm_s = p.wave_speed_m_s * 1000 * (1 + 0.15 * k)
        self.wave_phase = rng.uniform(0, 2 * np.pi, p.n_waves)
        self.sigma_up = max(p.meniscus_width_mm / p.mm_per_px / 2.0, 0.8)
        self.sigma_dn = max(0.4 * self.sigma_up, 0.8)
        self.band_shift = self._band_shift()

    def _band_shift(self) -> float:
        """Offset [px] from the drawn band centre to the darkest point of the blurred band.

        The band is asymmetric (meniscus above) and the air above is dimmer, so after the optical
        blur its minimum is not at the drawn centre; the band is drawn shifted by this offset so
        that the darkest point is exactly at the truth row ``water_line_rows``.
        """
        step = 0.005
        dy = np.arange(-10 * self.sigma_up - 10, 10 * self.sigma_dn + 10, step)
        f = self._water_profile(dy[:, None], np.zeros(1))[:, 0].astype(float)
        sb = self.params.blur_sigma_px
        if sb > 0:
            k = np.arange(-5 * sb, 5 * sb + step, step)
            g = np.exp(-0.5 * (k / sb) ** 2)
            f = np.convolve(f, g / g.sum(), mode="same")
            inner = np.abs(dy) < 5 * max(self.sigma_up, self.sigma_dn)  # away from the edges
            return float(dy[inner][np.argmin(f[inner])])
        return float(dy[np.argmin(f)])

    def _water_profile(self, rows: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """Multiplicative water-line factor (air dimming x dark band) at ``rows`` for lines ``eta``."""
        p = self.params
        air = p.air_transmission + (1 - p.air_transmission) * 0.5 * (
            1 + np.tanh((rows - eta[None, :]) / 1.0)
        )
        band = render.water_band(rows, eta.astype(np.float32), self.sigma_up, self.sigma_dn, 0.92)
        return air * band

    def _static_maps(self) -> None:
        p = self.params
        rng = np.random.default_rng([p.seed, 3])
        self.backlight = render.illumination(
            (self.H, self.W), p.background_grey, p.illumination_gradient, rng.uniform(0, 2 * np.pi)
        )
        rows = np.arange(self.H, dtype=np.float32)[:, None]
        t = 0.5 * (1 + np.tanh((rows - self.bottom_row) / 1.0))
        self.bottom_mult = (1 - (1 - _BOTTOM_TRANSMISSION) * t).astype(np.float32)
        self.sample_pts = _unit_disc_points(48)
        self.sample_pts_coarse = _unit_disc_points(24)

    # ------------------------------------------------------------------ kinematics
    def _check_frames(self, frames) -> np.ndarray:
        f = np.atleast_1d(np.asarray(frames))
        if f.size and (f.min() < 0 or f.max() >= self.params.n_frames):
            raise ValueError(
                f"frame index {f.min() if f.min() < 0 else f.max()} out of range: the scene "
                f"{self.params.name!r} has n_frames = {self.params.n_frames}"
            )
        return f.astype(int)

    def bead_x(self, i: int) -> np.ndarray:
        """Columns [px] of every bead at frame ``i`` (periodic wrap)."""
        x = self.bx0 + self.bv * i + self.margin
        return np.mod(x, self.period) - self.margin

    def positions(self, i: int) -> pd.DataFrame:
        """Every bead (transparent and opaque, intruder excluded) at frame ``i``.

        Columns: ``bead_index`` (row in the population), ``x_px``, ``y_px``, ``diameter_px``,
        ``u_px_frame`` (exact column displacement per frame), ``opaque``, ``layer`` (0 = front
        wall), ``saltating``.
        """
        i = int(self._check_frames(i)[0])
        return pd.DataFrame(
            {
                "bead_index": np.arange(len(self.bx0)),
                "x_px": self.bead_x(i),
                "y_px": self.by,
                "diameter_px": self.bd,
                "u_px_frame": self.bv,
                "opaque": self.bopaque,
                "layer": self.blayer,
                "saltating": self.bsalt,
            }
        )

    def _intruder_path(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact intruder centre ``(x_px, y_px, depth_mm)`` at ``frames`` (see module docstring)."""
        p = self.params
        t = np.asarray(frames, float) / p.fps
        lam = p.lambda_mm
        d0 = p.start_depth_ds * p.d_s_mm
        if p.intruder_u_m_s is None:

            def speed(depth):  # mm/s
                return 1000 * p.velocity_m_s(depth)
        else:

            def speed(depth):
                return np.full_like(np.asarray(depth, float), 1000 * p.intruder_u_m_s)

        u0 = float(speed(np.array(d0)))
        tp = p.plateau_s
        tau = np.maximum(t - tp, 0.0)
        s = np.minimum(t, tp) * u0  # streamwise distance [mm]
        depth = np.full_like(t, d0)
        if p.tan_alpha > 0 and u0 > 0:
            if p.intruder_u_m_s is None:
                kk = p.tan_alpha * 1000 * p.u_b_m_s / lam
                t_end = (math.exp(d0 / lam) - 1.0) / kk
                tr = np.minimum(tau, t_end)
                depth = lam * np.log(np.maximum(math.exp(d0 / lam) - kk * tr, 1.0))
            else:
                t_end = d0 / (p.tan_alpha * u0)
                tr = np.minimum(tau, t_end)
                depth = d0 - p.tan_alpha * u0 * tr
            s = (
                s
                + (d0 - depth) / p.tan_alpha
                + np.maximum(tau - t_end, 0) * float(speed(np.array(0.0)))
            )
        else:
            s = s + tau * u0
        x_start = p.start_x_frac * (self.W - 1)
        x_px = x_start + s / p.mm_per_px
        if p.flow_sign < 0:
            x_px = (self.W - 1) - x_px
        y_px = self.bed_row + depth / p.mm_per_px
        return x_px, y_px, depth

    @cached_property
    def _intruder_all(self):
        return self._intruder_path(np.arange(self.params.n_frames))

    def water_line_rows(self, i: int) -> np.ndarray:
        """Row of the water line (darkest point of its band) in every column of frame ``i`` [px]."""
        p = self.params
        cols = np.arange(self.W, dtype=float)
        s_mm = (cols if p.flow_sign > 0 else (self.W - 1 - cols)) * p.mm_per_px
        t = i / p.fps
        eta = np.full(self.W, p.water_row_px, float)
        for a, lw, c, ph in zip(
            self.wave_amp_px, self.wave_len_mm, self.wave_speed_mm_s, self.wave_phase
        ):
            eta += a * np.sin(2 * np.pi * (s_mm - c * t) / lw + ph)
        return eta

    # ------------------------------------------------------------------ rendering
    def contacts(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bead centres at frame ``i`` after the 3D exclusion around the intruder, which beads
        are seen in front of it and which are not drawn.

        Returns ``(x_px, y_px, in_front, gone)`` for every bead of the population. A transparent
        bead whose sphere would overlap the intruder's (centre distance below ``(d_l + d) / 2``
        in 3D, with the transverse offset of its layer) by less than its radius is pushed
        radially, in the image plane, to contact (the first shell of neighbours, touching the
        intruder in every layer); one deeper inside has been moved out of the way by the
        intruder and is not drawn (``gone``), so the shell does not pile up. ``in_front`` marks
        the beads between the front wall and the intruder's centre plane whose disc overlaps its
        silhouette (drawn in front of it when ``front_overlap``), plus the beads of the wall gap
        (``front_layers``).
        """
        p = self.params
        x = self.bead_x(i)
        y = self.by.copy()
        front = self.bfront.copy()
        gone = np.zeros(x.size, bool)
        if not (p.intruder and p.intruder_contacts):
            return x, y, front, gone
        xi, yi, _ = self._intruder_all
        cx, cy = float(xi[i]), float(yi[i])
        reach = 0.5 * (p.d_l_px + self.bd)  # contact distance of the centres in 3D [px]
        dx, dy = x - cx, y - cy
        near = (np.abs(dx) < reach) & (np.abs(dy) < reach) & ~self.bopaque
        j = np.flatnonzero(near)
        if j.size == 0:
            return x, y, front, gone
        rmin2 = reach[j] ** 2 - self._dt_px[j] ** 2
        rho = np.hypot(dx[j], dy[j])
        inside = (rmin2 > 0) & (rho * rho < rmin2)
        deep = inside & (rho < np.sqrt(np.maximum(rmin2, 0)) - 0.5 * self.bd[j])
        gone[j[deep]] = True
        push = inside & ~deep
        if np.any(push):
            k = j[push]
            rmin = np.sqrt(rmin2[push])
            r = np.maximum(rho[push], 1e-9)
            ux = np.where(rho[push] > 1e-9, dx[k] / r, 0.0)
            uy = np.where(rho[push] > 1e-9, dy[k] / r, 1.0)
            x[k] = cx + ux * rmin
            y[k] = cy + uy * rmin
            rho[push] = rmin
        if p.front_overlap:
            over = (self._dt_px[j] < 0) & (rho < reach[j]) & ~deep
            front[j[over]] = True
        front &= ~gone
        return x, y, front, gone

    def frame(self, i: int) -> np.ndarray:
        """Render frame ``i``: a (height_px, width_px) uint8 (uint16 if ``bit_depth == 16``) image."""
        i = int(self._check_frames(i)[0])
        p, pad, shape = self.params, self.pad, self.canvas
        H, W = self.H, self.W
        x, y, front, gone = self.contacts(i)
        crop = (slice(pad, pad + H), slice(pad, pad + W))
        b = self.back_idx
        with self._lock:
            logt = self._log_transmission(x[b], y[b], ~front[b] & ~gone[b]).reshape(shape)[crop]
            img = self.backlight * np.exp(logt * np.float32(_FIXED_SCALE))
        # opaque plane: intruder and black bed beads
        ox, oy, od = [x[self.opaque_idx]], [y[self.opaque_idx]], [self.bd[self.opaque_idx]]
        if p.intruder:
            xi, yi, _ = self._intruder_all
            ox.append(xi[i : i + 1])
            oy.append(yi[i : i + 1])
            od.append(np.array([p.d_l_px]))
        ox, oy, od = np.concatenate(ox), np.concatenate(oy), np.concatenate(od)
        lim = pad - (od + 3) / 2 - 1
        inside = (ox > -lim) & (ox < W - 1 + lim) & (oy > -lim) & (oy < H - 1 + lim)
        if np.any(inside):
            a_op = render.opaque_coverage(shape, ox[inside], oy[inside], od[inside], pad)
            img *= 1.0 - a_op[crop]
        img = self._composite_front(img, x, y, front)
        img = self._apply_water(img, self.water_line_rows(i))
        img *= self.bottom_mult
        rng = np.random.default_rng([p.seed, 7, i])
        return render.finish(img, p.blur_sigma_px, p.noise_sigma_grey, rng, p.bit_depth)

    def _composite_front(self, img, x, y, front) -> np.ndarray:
        """Beads in front of the opaque plane, layer by layer from the back.

        A transparent bead passes ``kappa`` of its light straight from behind it and refracts the
        rest: from the backlight (``front_refracted_from = "backlight"``: beads in front of the
        intruder show as grey patches on it) or from the local mean of what lies behind it over
        one bed-bead diameter (``"behind"``: a weak lens, glass in water, so a bead in front of
        the intruder in a grey bed stays dark).
        """
        p, pad, shape = self.params, self.pad, self.canvas
        H, W = self.H, self.W
        if not np.any(front):
            return img
        crop = (slice(pad, pad + H), slice(pad, pad + W))
        kappa = p.front_direct_fraction
        k_mean = max(3, round(p.d_s_px) | 1)
        for k in sorted(set(self.blayer[front].tolist()), key=lambda k: -self.layer_y_mm[k]):
            sel = front & (self.blayer == k)
            xs, ys = x[sel], y[sel]
            margin = 0.5 * self.bd[sel] + 2
            vis = (xs > -margin) & (xs < W - 1 + margin) & (ys > -margin) & (ys < H - 1 + margin)
            if not np.any(vis):
                continue
            args = (shape, xs[vis], ys[vis], self.bcls[sel][vis])
            a = render.splat_sprites(*args, self.cov, self.sprite_offsets, pad)[crop]
            ag = render.splat_sprites(*args, self.cov_g, self.sprite_offsets, pad)[crop]
            if p.front_refracted_from == "behind":
                behind = cv2.blur(img, (k_mean, k_mean), borderType=cv2.BORDER_REFLECT)
            else:
                behind = self.backlight
            img = img * (1.0 - a + kappa * ag) + (1.0 - kappa) * ag * behind
        return img

    def _log_transmission(self, x_back: np.ndarray, y_back: np.ndarray, on: np.ndarray):
        """Summed log-transmission of the transparent beads behind the opaque plane (canvas, flat).

        ``on`` is False for the beads drawn in front of the intruder in this frame. Sums are kept
        in fixed point (int32, 2^-22 per unit): integer addition is exact, so the canvas can be
        updated incrementally, only for beads whose quantised position (or ``on``) changed since
        the previous frame (most of a bed's beads are deep and slow), and still equal a fresh sum
        bit for bit: random access and sequential rendering give identical frames.
        """
        phases = self.params.subpixel_phases
        ix, px = render._phase_index(x_back + self.pad, phases)
        iy, py = render._phase_index(y_back + self.pad, phases)
        cls = self._back_cls
        st = self._acc
        n = ix.size
        if st is not None:
            changed = np.flatnonzero(
                (ix != st["ix"])
                | (px != st["px"])
                | (iy != st["iy"])
                | (py != st["py"])
                | (on != st["on"])
            )
            if changed.size < 0.5 * n:
                acc = st["acc"]
                c = changed
                old_on, new_on = st["on"][c], on[c]
                vals_old = self._log_t_fixed[cls[c], st["py"][c], st["px"][c]] * old_on[:, None]
                vals_new = self._log_t_fixed[cls[c], py[c], px[c]] * new_on[:, None]
                self._scatter(acc, st["iy"][c], st["ix"][c], -vals_old)
                self._scatter(acc, iy[c], ix[c], vals_new)
                st.update(ix=ix, px=px, iy=iy, py=py, on=on)
                return acc
        acc = np.zeros(self.canvas[0] * self.canvas[1], np.int32)
        vals = self._log_t_fixed[cls, py, px] * on[:, None]
        self._scatter(acc, iy, ix, vals)
        self._acc = {"ix": ix, "px": px, "iy": iy, "py": py, "on": on.copy(), "acc": acc}
        return acc

    def _scatter(self, acc: np.ndarray, iy: np.ndarray, ix: np.ndarray, vals: np.ndarray) -> None:
        w = self.canvas[1]
        base = (iy * w + ix).astype(np.int32)
        np.add.at(acc, (base[:, None] + self._flat_off[None, :]).ravel(), vals.reshape(-1))

    def _apply_water(self, img: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """Dim the air above the surface and draw the dark water-line band (rows near it only)."""
        p = self.params
        lo = int(max(np.floor(eta.min() - 5 * self.sigma_up - 3), 0))
        hi = int(min(np.ceil(eta.max() + 5 * self.sigma_dn + 3) + 1, self.H))
        img[:lo] *= p.air_transmission
        if hi > lo:
            rows = np.arange(lo, hi, dtype=np.float32)[:, None]
            img[lo:hi] *= self._water_profile(rows, eta - self.band_shift)
        return img

    # ------------------------------------------------------------------ truth
    def _z_mm(self, y_px):
        return (self.origin_row - np.asarray(y_px, float)) * self.params.mm_per_px

    def _x_mm(self, x_px):
        p = self.params
        x = np.asarray(x_px, float)
        return (x if p.flow_sign > 0 else (self.W - 1 - x)) * p.mm_per_px

    def _visible(
        self, x: np.ndarray, y: np.ndarray, d: np.ndarray, front=None, fine: bool = False
    ) -> np.ndarray:
        """Visible fraction of discs: frame-edge clipping (analytic) and cover by the beads in
        front of them, ``front = (x_px, y_px, in_front)`` of :meth:`contacts` (sampled on a grid
        of ~1800 points per disc if ``fine``, else ~450)."""
        x, y, d = (np.asarray(a, float) for a in (x, y, d))
        r = d / 2
        vis = _inside_fraction(x + 0.5, r) * _inside_fraction(self.W - 0.5 - x, r)
        vis *= _inside_fraction(y + 0.5, r) * _inside_fraction(self.H - 0.5 - y, r)
        if front is None or not np.any(front[2]):
            return vis
        sel = front[2]
        fx, fy, fr = front[0][sel], front[1][sel], self.bd[sel] / 2
        near_all = (np.abs(fx[None, :] - x[:, None]) < fr + r[:, None]) & (
            np.abs(fy[None, :] - y[:, None]) < fr + r[:, None]
        )
        near_all &= (vis > 0)[:, None]
        jj, mm = np.nonzero(near_all)  # (disc, front bead) pairs, sorted by disc
        if jj.size == 0:
            return vis
        pts = self.sample_pts if fine else self.sample_pts_coarse
        # sample points of every disc concerned, tested against each of its front neighbours
        px = x[jj, None] + r[jj, None] * pts[None, :, 0]  # (pairs, P)
        py = y[jj, None] + r[jj, None] * pts[None, :, 1]
        cov = (px - fx[mm, None]) ** 2 + (py - fy[mm, None]) ** 2 < fr[mm, None] ** 2
        starts = np.flatnonzero(np.r_[True, jj[1:] != jj[:-1]])
        covered = np.logical_or.reduceat(cov, starts, axis=0)  # (discs, P)
        discs = jj[starts]
        qx, qy = px[starts], py[starts]
        ok = (qx >= -0.5) & (qx < self.W - 0.5) & (qy >= -0.5) & (qy < self.H - 0.5)
        vis[discs] = np.mean(ok & ~covered, axis=1)
        return vis


def _inside_fraction(h: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Fraction of a disc of radius ``r`` on the inner side of a line at signed distance ``h``."""
    h = np.asarray(h, float)
    r = np.asarray(r, float)
    u = np.clip(h / r, -1.0, 1.0)
    return 0.5 + (u * np.sqrt(1 - u * u) + np.arcsin(u)) / np.pi


def _unit_disc_points(n: int) -> np.ndarray:
    """Regular grid of sample points inside the unit disc (``~pi n^2 / 4`` points)."""
    g = (np.arange(n) + 0.5) / n * 2 - 1
    gx, gy = np.meshgrid(g, g)
    m = gx**2 + gy**2 < 1
    return np.column_stack([gx[m], gy[m]])
