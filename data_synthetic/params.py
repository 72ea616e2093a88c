"""The parameters of a synthetic scene: one frozen dataclass, every field with its unit in its name.

Geometry of a scene (image rows grow downward; ``z`` grows upward)::

    row 0 ───────────────────────────────── top of the frame (air above the water)
    water_row_px ~~~~~~~~~~~~~~~~~~~~~~~~~~~ mean water line (moving waves around it)
       │ h_w_mm                                 saltating beads (sparse, faster)
    bed_row ──────────────────────────────── bed line, z = h_b   (u = u_b)
       │ h_b_mm                                 bed: u(z) = u_b exp((z - h_b) / lambda)
    bottom_row ───────────────────────────── flume bottom, z = 0 (often below the frame)

``bed_row = water_row_px + h_w_mm / mm_per_px`` and ``bottom_row = bed_row + h_b_mm / mm_per_px``
(:attr:`SceneParams.bed_row_px`, :attr:`SceneParams.bottom_row_px`). The bottom is written into
``experiment.toml`` (``recording.bottom_row``) only when it lies inside the frame; the truth tables
then measure ``z_mm`` from the bottom, otherwise from the bed line, exactly like
``flume.calibration.Calibration``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SceneParams"]

FLOWS = ("left-to-right", "right-to-left")


def _f(default, doc: str, unit: str = "1"):
    return field(default=default, metadata={"doc": doc, "unit": unit})


@dataclass(frozen=True)
class SceneParams:
    """Everything that defines a synthetic recording (see the module docstring for the geometry).

    Every field can be overridden with :func:`dataclasses.replace`; derived quantities
    (rows, number of bead layers, lambda in mm) are properties, so they follow the overrides.
    """

    # --- identity and experiment description (written to experiment.toml) ---
    name: str = _f("synthetic", "recording name (experiment.toml `name`)", "")
    # field names follow the experiment file (flume.config): fps, mm_per_px, rho_p, rho_f, nu, ...
    fps: float = _f(260.0, "frame rate (experiment.toml recording.fps)", "frames/s")
    mm_per_px: float = _f(0.1, "image scale", "mm/px")
    flow: str = _f("left-to-right", "streamwise direction in the image", "")
    flume_width_mm: float = _f(15.0, "flume width W (transverse, along the camera axis)", "mm")
    slope: float = _f(0.10, "bed slope tan(theta)", "1")
    water_discharge_l_s: float = _f(0.065, "water discharge Q_w", "L/s")
    sediment_discharge_kg_h: float = _f(30.0, "sediment feed rate Q_s", "kg/h")
    d_s_mm: float = _f(2.0, "bed (transparent) bead diameter d_s", "mm")
    d_l_mm: float = _f(5.0, "intruder diameter d_l", "mm")
    rho_p: float = _f(2500.0, "grain density", "kg/m^3")
    phi_max: float = _f(0.61, "random close volume fraction", "1")
    rho_f: float = _f(1000.0, "fluid density", "kg/m^3")
    nu: float = _f(1.0e-6, "kinematic viscosity", "m^2/s")

    # --- frames ---
    n_frames: int = _f(200, "number of frames", "frames")
    width_px: int = _f(1024, "frame width", "px")
    height_px: int = _f(500, "frame height", "px")
    seed: int = _f(0, "random seed (bead population, waves, noise)", "")
    bit_depth: int = _f(8, "output bit depth: 8 (uint8) or 16 (uint16)", "bit")

    # --- geometry ---
    water_row_px: float = _f(100.0, "image row of the mean water line", "px")
    h_w_mm: float = _f(8.9, "mean water depth above the bed line", "mm")
    h_b_mm: float = _f(60.0, "bed-line elevation above the flume bottom", "mm")

    # --- bed population ---
    n_layers: int | None = _f(
        None, "transverse bead layers (None: round(W / d_s), at least 1)", "layers"
    )
    bed_area_fraction: float = _f(0.80, "2D area fraction of beads in each layer (0: no bed)", "1")
    d_s_spread: float = _f(0.03, "relative standard deviation of bed-bead diameters", "1")
    bed_roughness_ds: float = _f(
        0.35, "half-range of the bed-surface bead tops around the bed line", "d_s"
    )
    saltating_beads_per_m: float = _f(
        60.0, "saltating beads above the bed line, per metre of flume per layer", "1/m"
    )
    saltation_height_ds: float = _f(
        0.8, "mean height of saltating bead bottoms above the bed line (exponential)", "d_s"
    )
    front_area_fraction: float = _f(
        0.3, "area fraction of the bead layers in the wall gap in front of the intruder", "1"
    )
    opaque_fraction: float = _f(0.0, "number fraction of opaque (black) bed beads", "1")
    opaque_d_mm: float | None = _f(None, "diameter of opaque bed beads (None: d_l_mm)", "mm")

    # --- velocity profile ---
    u_b_m_s: float = _f(0.05, "grain velocity at the bed line u_b", "m/s")
    lambda_ds: float = _f(0.7, "e-folding length of the bed velocity profile", "d_s")

    # --- intruder trajectory ---
    intruder: bool = _f(True, "render the opaque intruder", "")
    start_depth_ds: float = _f(
        2.5, "initial depth of the intruder centre below the bed line", "d_s"
    )
    start_x_frac: float = _f(0.15, "initial centre, as a fraction of the width from upstream", "1")
    plateau_s: float = _f(0.3, "waiting time at the initial depth before the rise", "s")
    tan_alpha: float = _f(0.34, "slope dz/dx of the rise", "1")
    intruder_u_m_s: float | None = _f(
        None, "streamwise intruder velocity (None: u(z) at its centre)", "m/s"
    )
    intruder_wall_gap_mm: float = _f(
        0.0, "gap between the front wall and the intruder (beads fit in front if >= d_s)", "mm"
    )

    # --- water line ---
    wave_amplitude_mm: float = _f(0.5, "amplitude of each of the water-surface waves", "mm")
    wave_length_mm: float = _f(60.0, "wavelength of the longest surface wave", "mm")
    wave_speed_m_s: float = _f(0.3, "phase speed of the surface waves (downstream)", "m/s")
    n_waves: int = _f(3, "number of superposed sinusoidal surface waves", "")
    meniscus_width_mm: float = _f(2.0, "width of the dark water-line band (above the line)", "mm")

    # --- optics and sensor ---
    background_grey: float = _f(215.0, "backlight level below the water (8-bit grey)", "grey")
    air_transmission: float = _f(0.95, "relative brightness above the water line", "1")
    illumination_gradient: float = _f(
        0.08, "relative brightness change of the backlight across the frame", "1"
    )
    noise_sigma_grey: float = _f(2.0, "Gaussian sensor noise (8-bit grey levels)", "grey")
    blur_sigma_px: float = _f(0.6, "Gaussian optical blur", "px")
    bead_interior_transmission: float = _f(
        0.93,
        "transmission of a transparent bead's centre (solved from layer_transmission when that "
        "is set)",
        "1",
    )
    bead_rim_transmission: float = _f(0.4, "transmission at the darkest point of the rim", "1")
    bead_rim_width: float = _f(
        0.07, "width of a bead's dark refracting rim (and of its inward fade)", "radius"
    )
    layer_transmission: float | None = _f(
        0.89,
        "mean transmission of one transverse layer of bed beads (at bed_area_fraction); the "
        "bead interior is solved from it, and light crossing n layers multiplies n such "
        "transmissions (None: use bead_interior_transmission as given)",
        "1",
    )
    bed_mean_transmission: float | None = _f(
        None,
        "mean transmission of the whole bed across the flume width; overrides "
        "layer_transmission with its n_layers-th root (None: layer_transmission^n_layers)",
        "1",
    )
    intruder_contacts: bool = _f(
        True,
        "3D exclusion around the intruder: bed beads that would overlap it in 3D are pushed "
        "radially to contact, so neighbours touch it in every layer",
        "",
    )
    front_overlap: bool = _f(
        False,
        "beads between the front wall and the intruder's equator plane whose disc overlaps the "
        "intruder's silhouette are drawn in front of it (False: behind it, hidden, so the "
        "intruder is fully visible)",
        "",
    )
    front_direct_fraction: float = _f(
        0.6,
        "share of a front bead's light that comes straight from behind it (the rest is refracted "
        "backlight, which makes beads in front of an opaque object visible)",
        "1",
    )
    front_refracted_from: str = _f(
        "backlight",
        "where the refracted share of a front bead's light comes from: 'backlight' (the panel, "
        "through the bed) or 'behind' (the local mean of what lies behind it over one d_s: a "
        "weak lens, so a bead in front of the intruder in a grey bed stays dark)",
        "",
    )
    subpixel_phases: int = _f(32, "sub-pixel phases of the precomputed bead sprites", "1/px")

    def __post_init__(self) -> None:
        checks = [
            ("fps", self.fps > 0, "> 0"),
            ("mm_per_px", self.mm_per_px > 0, "> 0"),
            ("d_s_mm", self.d_s_mm > 0, "> 0"),
            ("d_l_mm", self.d_l_mm > 0, "> 0"),
            ("flume_width_mm", self.flume_width_mm >= self.d_s_mm, ">= d_s_mm"),
            ("n_frames", self.n_frames >= 1, ">= 1"),
            ("width_px", self.width_px >= 16, ">= 16"),
            ("height_px", self.height_px >= 16, ">= 16"),
            ("bit_depth", self.bit_depth in (8, 16), "8 or 16"),
            ("bed_area_fraction", 0.0 <= self.bed_area_fraction <= 0.88, "in [0, 0.88]"),
            ("opaque_fraction", 0.0 <= self.opaque_fraction <= 1.0, "in [0, 1]"),
            ("u_b_m_s", self.u_b_m_s >= 0, ">= 0"),
            ("lambda_ds", self.lambda_ds > 0, "> 0"),
            ("tan_alpha", self.tan_alpha >= 0, ">= 0"),
            ("start_depth_ds", self.start_depth_ds >= 0, ">= 0"),
            ("plateau_s", self.plateau_s >= 0, ">= 0"),
            ("noise_sigma_grey", self.noise_sigma_grey >= 0, ">= 0"),
            ("blur_sigma_px", self.blur_sigma_px >= 0, ">= 0"),
            ("subpixel_phases", 1 <= self.subpixel_phases <= 128, "in [1, 128]"),
            ("n_waves", self.n_waves >= 0, ">= 0"),
            ("front_direct_fraction", 0 <= self.front_direct_fraction <= 1, "in [0, 1]"),
            ("bead_rim_width", 0.02 <= self.bead_rim_width <= 0.5, "in [0.02, 0.5]"),
            ("bead_rim_transmission", 0 <= self.bead_rim_transmission <= 1, "in [0, 1]"),
            (
                "layer_transmission",
                self.layer_transmission is None or 0 < self.layer_transmission <= 1,
                "None or in (0, 1]",
            ),
            (
                "bed_mean_transmission",
                self.bed_mean_transmission is None or 0 < self.bed_mean_transmission <= 1,
                "None or in (0, 1]",
            ),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(
                    f"SceneParams.{name} = {getattr(self, name)!r}; expected {expected}"
                )
        if self.front_refracted_from not in ("backlight", "behind"):
            raise ValueError(
                f"SceneParams.front_refracted_from = {self.front_refracted_from!r}; expected "
                "'backlight' or 'behind'"
            )
        if self.flow not in FLOWS:
            raise ValueError(f"SceneParams.flow = {self.flow!r}; expected one of {FLOWS}")
        if self.n_layers is not None and self.n_layers < 1:
            raise ValueError(f"SceneParams.n_layers = {self.n_layers!r}; expected >= 1 or None")
        if not 0 <= self.water_row_px < self.bed_row_px:
            raise ValueError(
                f"SceneParams.water_row_px = {self.water_row_px!r}: the water line must be inside the "
                f"frame and above the bed line (row {self.bed_row_px:.1f})"
            )

    # --- derived quantities ---
    @property
    def flow_sign(self) -> int:
        """+1 when the flow goes towards increasing columns, -1 otherwise."""
        return 1 if self.flow == "left-to-right" else -1

    @property
    def bed_row_px(self) -> float:
        """Image row of the bed line (z = h_b) [px]."""
        return self.water_row_px + self.h_w_mm / self.mm_per_px

    @property
    def bottom_row_px(self) -> float:
        """Image row of the flume bottom (z = 0) [px]; may be below the frame."""
        return self.bed_row_px + self.h_b_mm / self.mm_per_px

    @property
    def bottom_visible(self) -> bool:
        """True when the flume bottom lies inside the frame (it is then written to the TOML)."""
        return self.bottom_row_px <= self.height_px - 1

    @property
    def origin_row_px(self) -> float:
        """Row of z = 0 in the truth tables: the bottom if visible, else the bed line."""
        return self.bottom_row_px if self.bottom_visible else self.bed_row_px

    @property
    def layers(self) -> int:
        """Number of transverse bead layers."""
        if self.n_layers is not None:
            return int(self.n_layers)
        return max(1, round(self.flume_width_mm / self.d_s_mm))

    @property
    def layer_mean_transmission(self) -> float | None:
        """Mean transmission of one bead layer [1] (None: from the bead profile as given)."""
        if self.bed_mean_transmission is not None:
            return float(self.bed_mean_transmission) ** (1.0 / self.layers)
        return self.layer_transmission

    @property
    def lambda_mm(self) -> float:
        """e-folding length of the bed velocity profile [mm]."""
        return self.lambda_ds * self.d_s_mm

    @property
    def d_s_px(self) -> float:
        return self.d_s_mm / self.mm_per_px

    @property
    def d_l_px(self) -> float:
        return self.d_l_mm / self.mm_per_px

    @property
    def opaque_diameter_mm(self) -> float:
        return self.d_l_mm if self.opaque_d_mm is None else self.opaque_d_mm

    def velocity_m_s(self, depth_mm) -> np.ndarray:
        """Exact streamwise grain velocity [m/s] at a depth below the bed line [mm].

        ``u = u_b exp(-depth / lambda)`` in the bed (depth >= 0) and its tangent continuation
        ``u = u_b (1 - depth / lambda)`` above it (saltating layer, depth < 0): continuous with a
        continuous shear rate ``u_b / lambda`` at the bed line.
        """
        d = np.asarray(depth_mm, dtype=float)
        lam = self.lambda_mm
        return np.where(
            d >= 0,
            self.u_b_m_s * np.exp(-np.maximum(d, 0) / lam),
            self.u_b_m_s * (1.0 - np.minimum(d, 0) / lam),
        )

    def to_dict(self) -> dict:
        """All fields as a plain dict (JSON-serialisable)."""
        return dataclasses.asdict(self)

    @staticmethod
    def field_docs() -> dict[str, tuple[str, str]]:
        """``{field: (unit, doc)}`` for every field (used by the CLI listing)."""
        return {
            f.name: (f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(SceneParams)
        }
