"""Presets: the thesis configurations (Table IV.1), ``occluded``, ``bimodal2d`` and the nuisance
sweep ``sweep0``-``sweep7``.

Each thesis row gives d_s, W/d_s (W = 15 mm), d_l, Q_s and Q_w; the frame rate is the thesis'
(130 frames/s for d_s = 4-5 mm, 260 for 2 mm, section IV.5) and the mean water depth h_w that of
Table IV.2. The scale puts ~20 px across a bed bead. The 1024 x 500 frame shows the flume bottom
(60 mm below the bed line) when it fits with the water depth and some air above, otherwise the
water line sits at ~22 % of the height and the bottom is below the frame.

Velocities are physical but chosen so that the intruder visibly moves within a few hundred frames:
``u_b`` = 0.05 m/s (Sh1) or 0.08 m/s (Sh2), ``lambda = 0.7 d_s``, start depth 2 d_s.

- ``occluded``: Sh2W2r2.5 with the intruder one bead diameter away from the front wall, so that
  sparse beads in the gap partly cover it (``visible_fraction`` < 1 in some frames).
- ``sweep0``-``sweep7``: Table IV.1 configurations with other optics (:data:`NUISANCE_SWEEP`): bed
  mean transmission 0.3-0.8, rim darkness and width, blur, noise, beads in front of the
  intruder's edge, another scale.
- ``bimodal2d``: a one-bead-wide flume like the BeadTracking frames in ``shared/real`` (0.2056
  mm/px, 130 frames/s, black 6 mm beads among transparent 4 mm ones, flow right to left), with
  truth for every opaque bead.
"""

from __future__ import annotations

import dataclasses

from .params import SceneParams

__all__ = ["NUISANCE_SWEEP", "THESIS_TABLE_IV1", "list_presets", "preset", "sweep_names"]

# Table IV.1: name, d_s [mm], W/d_s, d_l [mm], Q_s [kg/h], Q_w [L/s]
THESIS_TABLE_IV1 = (
    ("Sh1W1r1", 5.0, 3.0, 5.0, 16.0, 0.075),
    ("Sh1W1r1.2", 5.0, 3.0, 6.0, 16.0, 0.075),
    ("Sh1W1r1.7", 5.0, 3.0, 8.6, 16.0, 0.075),
    ("Sh1W1r1.8", 5.0, 3.0, 9.2, 16.0, 0.075),
    ("Sh1W1r2.5", 5.0, 3.0, 12.7, 16.0, 0.075),
    ("Sh1W1r3.2", 4.0, 3.75, 12.7, 16.0, 0.054),
    ("Sh1W2r2.5", 2.0, 7.5, 5.0, 8.0, 0.023),
    ("Sh2W2r2.5", 2.0, 7.5, 5.0, 30.0, 0.065),
    ("Sh2W2r3", 2.0, 7.5, 6.0, 30.0, 0.065),
    ("Sh2W2r4.3", 2.0, 7.5, 8.6, 30.0, 0.065),
    ("Sh2W2r5.3", 2.0, 7.5, 10.6, 30.0, 0.065),
)

# Table IV.2: mean water depth h_w [mm] by configuration prefix
_H_W_MM = {"Sh1W1r3.2": 9.5, "Sh1W1": 11.0, "Sh1W2": 4.8, "Sh2W2": 8.9}

_BED_DEPTH_MM = 60.0  # obstacle height at the flume outlet (section IV.1)
_BEAD_PX = 20.0  # target bed-bead diameter in the image
_FRAME = (1024, 500)


def _h_w(name: str) -> float:
    for key in sorted(_H_W_MM, key=len, reverse=True):
        if name.startswith(key):
            return _H_W_MM[key]
    raise KeyError(name)


def _layout(mm_per_px: float, h_w_mm: float, h_b_mm: float, height_px: int) -> float:
    """Mean water-line row: bottom 20 px above the frame's lower edge if everything fits."""
    bottom = height_px - 20
    water = bottom - (h_b_mm + h_w_mm) / mm_per_px
    return water if water >= 0.12 * height_px else 0.22 * height_px


def _thesis(name, d_s, w_ratio, d_l, q_s, q_w) -> SceneParams:
    mpp = d_s / _BEAD_PX
    h_w = _h_w(name)
    return SceneParams(
        name=name,
        fps=130.0 if d_s >= 4 else 260.0,
        mm_per_px=mpp,
        flume_width_mm=round(w_ratio * d_s, 6),
        slope=0.10,
        water_discharge_l_s=q_w,
        sediment_discharge_kg_h=q_s,
        d_s_mm=d_s,
        d_l_mm=d_l,
        width_px=_FRAME[0],
        height_px=_FRAME[1],
        water_row_px=_layout(mpp, h_w, _BED_DEPTH_MM, _FRAME[1]),
        h_w_mm=h_w,
        h_b_mm=_BED_DEPTH_MM,
        u_b_m_s=0.05 if name.startswith("Sh1") else 0.08,
        lambda_ds=0.7,
        start_depth_ds=2.0,
    )


def _presets() -> dict[str, SceneParams]:
    out = {row[0]: _thesis(*row) for row in THESIS_TABLE_IV1}
    base = out["Sh2W2r2.5"]
    out["occluded"] = dataclasses.replace(
        base,
        name="occluded",
        intruder_wall_gap_mm=base.d_s_mm,
        front_area_fraction=0.35,
        start_depth_ds=1.5,
    )
    mpp = 0.2056
    h_b, h_w = 40.0, 12.0
    out["bimodal2d"] = SceneParams(
        name="bimodal2d",
        fps=130.0,
        mm_per_px=mpp,
        flow="right-to-left",
        flume_width_mm=6.5,
        slope=0.10,
        water_discharge_l_s=0.02,
        sediment_discharge_kg_h=5.0,
        d_s_mm=4.0,
        d_l_mm=6.0,
        width_px=_FRAME[0],
        height_px=_FRAME[1],
        water_row_px=_layout(mpp, h_w, h_b, _FRAME[1]),
        h_w_mm=h_w,
        h_b_mm=h_b,
        n_layers=1,
        opaque_fraction=0.7,
        opaque_d_mm=6.0,
        bed_area_fraction=0.83,
        bed_roughness_ds=0.6,
        u_b_m_s=0.03,
        lambda_ds=0.7,
        start_depth_ds=2.0,
        saltating_beads_per_m=40.0,
    )
    _sweep(out)
    return out


# Nuisance sweep: what a camera looking through the flume width may show beyond the geometry of
# Table IV.1 (name, base configuration, bed mean transmission across the width, rim transmission,
# rim width [radius], blur [px], noise [grey], other overrides). Bed transmission 0.3-0.8 of the
# backlight, dark to faint rims, thin to wide ones, sharp to soft optics, clean to noisy sensors;
# some with beads in front of the intruder's edge (the wall wedge, W/d_s = 7.5) refracting what
# lies behind them, one at the 0.07 mm/px of a 1024 px field of view over 72 mm. A bed of many
# layers can only be bright with faint rims: where the bead interior would have to pass more than
# the backlight, the renderer lightens the rim instead (Scene.bead_levels, truth/params.json).
NUISANCE_SWEEP = (
    ("sweep0", "Sh2W2r2.5", 0.30, 0.20, 0.06, 0.6, 2.0, {}),
    ("sweep1", "Sh2W2r2.5", 0.45, 0.35, 0.05, 1.5, 1.0, {}),
    ("sweep2", "Sh2W2r2.5", 0.60, 0.50, 0.04, 0.4, 4.0, {}),
    ("sweep3", "Sh2W2r2.5", 0.80, 0.30, 0.06, 1.0, 3.0, {}),
    (
        "sweep4",
        "Sh2W2r3",
        0.35,
        0.15,
        0.05,
        1.2,
        2.5,
        {"front_overlap": True, "front_refracted_from": "behind"},
    ),
    ("sweep5", "Sh2W2r5.3", 0.50, 0.25, 0.05, 0.8, 2.0, {"front_overlap": True}),
    ("sweep6", "Sh1W1r1", 0.40, 0.30, 0.08, 0.9, 3.0, {}),
    (
        "sweep7",
        "Sh2W2r2.5",
        0.40,
        0.30,
        0.055,
        0.7,
        2.0,
        {"mm_per_px": 0.07, "front_overlap": True, "front_refracted_from": "behind"},
    ),
)


def _sweep(out: dict[str, SceneParams]) -> None:
    for name, base, t_bed, rim, width, blur, noise, extra in NUISANCE_SWEEP:
        out[name] = dataclasses.replace(
            out[base],
            name=name,
            bed_mean_transmission=t_bed,
            bead_rim_transmission=rim,
            bead_rim_width=width,
            blur_sigma_px=blur,
            noise_sigma_grey=noise,
            **extra,
        )


def sweep_names() -> list[str]:
    """Names of the nuisance-sweep presets (``sweep0``, ...; see :data:`NUISANCE_SWEEP`)."""
    return [row[0] for row in NUISANCE_SWEEP]


def list_presets() -> dict[str, str]:
    """Preset names with a one-line description (d_s, d_l, W/d_s, fps, scale, h_w)."""
    out = {}
    for name, p in _presets().items():
        out[name] = (
            f"d_s={p.d_s_mm:g} mm, d_l={p.d_l_mm:g} mm, W/d_s={p.flume_width_mm / p.d_s_mm:g} "
            f"({p.layers} layers), fps={p.fps:g}, {p.mm_per_px:g} mm/px "
            f"(d_s={p.d_s_px:.0f} px), h_w={p.h_w_mm:g} mm, u_b={p.u_b_m_s:g} m/s, "
            f"bottom {'visible' if p.bottom_visible else 'below the frame'}, flow {p.flow}"
        )
    return out


def preset(name: str, **overrides) -> SceneParams:
    """The :class:`SceneParams` of a preset, with any field overridden.

    Parameters
    ----------
    name : str
        A row of Table IV.1 (``"Sh2W2r2.5"``, ...), ``"occluded"`` or ``"bimodal2d"``.
    **overrides
        Field values, e.g. ``n_frames=200, seed=0, flow="right-to-left"``.

    Raises
    ------
    ValueError
        Unknown preset name or field.
    """
    presets = _presets()
    if name not in presets:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(presets)}")
    fields = {f.name for f in dataclasses.fields(SceneParams)}
    bad = sorted(set(overrides) - fields)
    if bad:
        raise ValueError(f"preset({name!r}): unknown SceneParams field(s) {bad}")
    p = presets[name]
    if overrides:
        p = dataclasses.replace(p, **overrides)
    return p
