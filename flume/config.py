"""The experiment description: one recording = one TOML file, loaded into typed, validated settings.

Every table of the file maps to a frozen dataclass below. Each field carries metadata (``unit``,
``min``, ``max``, ``doc``) which the loader uses to check the value and the documentation uses to
describe it. Unknown keys are errors, so a typo never passes silently. Values keep the units their
names carry (``d_s_mm``); SI properties (``d_s_m``) are what the library computes with.

Examples
--------
>>> exp = load_experiment("experiment.toml")            # doctest: +SKIP
>>> exp.grains.d_l_m, exp.recording.fps                  # doctest: +SKIP
(0.005, 260.0)
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "ConfigError",
    "Experiment",
    "FlowSettings",
    "FluidSettings",
    "FlumeSettings",
    "GrainSettings",
    "LinesSettings",
    "ProcessingSettings",
    "RecordingSettings",
    "StatsSettings",
    "TrackSettings",
    "VelocitySettings",
    "describe",
    "experiment_from_dict",
    "load_experiment",
]


class ConfigError(ValueError):
    """An experiment file that is missing a key, has a wrong type or a value out of range."""


def _meta(
    doc: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    return {"doc": doc, "unit": unit, "min": lo, "max": hi, "lo_open": lo_open, "choices": choices}


def _req(doc: str, unit: str = "", lo=None, hi=None, **kw):
    """A required field (no default)."""
    return field(metadata=_meta(doc, unit, lo, hi, **kw))


def _opt(default, doc: str, unit: str = "", lo=None, hi=None, **kw):
    if isinstance(default, list | dict):
        return field(
            default_factory=lambda: type(default)(default), metadata=_meta(doc, unit, lo, hi, **kw)
        )
    return field(default=default, metadata=_meta(doc, unit, lo, hi, **kw))


# --------------------------------------------------------------------------------------------------
# Physical description of the experiment
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecordingSettings:
    """Where the frames are and how to read them."""

    source: str = _req(
        "image folder, glob, multi-page TIFF or video file, relative to the TOML file"
    )
    fps: float = _req("frame rate of the recording", "frames/s", 0.0, 1e6, lo_open=True)
    mm_per_px: float = _req("image scale", "mm/px", 0.0, 100.0, lo_open=True)
    flow: str = _opt(
        "left-to-right",
        "streamwise direction of the flow in the image",
        choices=("left-to-right", "right-to-left"),
    )
    roi: list[int] | None = _opt(None, "region of interest x0, y0, x1, y1 (x1, y1 exclusive)", "px")
    bottom_row: float | None = _opt(
        None,
        "image row of the flume bottom (z = 0); without it z = 0 at the mean bed line",
        "px",
        0.0,
    )
    bad_frames: str = _opt(
        "fail",
        "an unreadable frame stops the run (fail) or is left out as a gap (skip)",
        choices=("fail", "skip"),
    )
    max_bad_fraction: float = _opt(
        0.01,
        "with bad_frames = skip, the run still fails when more frames than this share are bad",
        "1",
        0.0,
        1.0,
    )

    @property
    def flow_sign(self) -> int:
        """+1 when the flow goes towards increasing image columns, -1 otherwise."""
        return 1 if self.flow == "left-to-right" else -1


@dataclass(frozen=True)
class FlumeSettings:
    width_mm: float = _req("flume width W", "mm", 0.0, 10_000.0, lo_open=True)
    slope: float = _req("bed slope tan(theta)", "1", 0.0, 1.0)

    @property
    def width_m(self) -> float:
        return self.width_mm * 1e-3


@dataclass(frozen=True)
class FlowSettings:
    water_discharge_l_s: float = _req("water discharge Q_w", "L/s", 0.0, 1e4, lo_open=True)
    sediment_discharge_kg_h: float = _opt(0.0, "sediment feed rate Q_s", "kg/h", 0.0, 1e6)

    @property
    def water_discharge_m3_s(self) -> float:
        return self.water_discharge_l_s * 1e-3


@dataclass(frozen=True)
class GrainSettings:
    d_s_mm: float = _req("bed bead diameter d_s", "mm", 0.0, 1000.0, lo_open=True)
    d_l_mm: float = _req("intruder diameter d_l", "mm", 0.0, 1000.0, lo_open=True)
    rho_p: float = _opt(2500.0, "grain density", "kg/m^3", 0.0, 25_000.0, lo_open=True)
    phi_max: float = _opt(0.61, "maximum (random close) volume fraction of the bed", "1", 0.0, 0.74)

    @property
    def d_s_m(self) -> float:
        return self.d_s_mm * 1e-3

    @property
    def d_l_m(self) -> float:
        return self.d_l_mm * 1e-3

    @property
    def size_ratio(self) -> float:
        return self.d_l_mm / self.d_s_mm


@dataclass(frozen=True)
class FluidSettings:
    rho_f: float = _opt(1000.0, "fluid density", "kg/m^3", 0.0, 25_000.0, lo_open=True)
    nu: float = _opt(1.0e-6, "kinematic viscosity", "m^2/s", 0.0, 1.0, lo_open=True)


# --------------------------------------------------------------------------------------------------
# Processing tunables, one table per stage. Defaults are the thesis' where it gives them.
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackSettings:
    mode: str = _opt("intruder", "what to track", choices=("intruder", "all"))
    table: str = _opt(
        "csv",
        "format of the tracks table (parquet: tracks.parquet, needs the 'parquet' extra)",
        choices=("csv", "parquet"),
    )
    every: int = _opt(1, "frame stride: track every N-th frame", "frames", 1, 1e9)
    memory: int = _opt(
        5, "frames a bead may vanish and keep its identity (trackpy memory)", "frames", 0
    )
    search_window_d: float = _opt(
        1.5, "half-size of the intruder search window around its prediction", "d_l", 0.5, 50
    )
    min_visible_fraction: float = _opt(
        0.6, "below this visible disc fraction a centre is flagged unreliable", "1", 0.0, 1.0
    )
    max_speed_m_s: float | None = _opt(
        None,
        "largest bead speed, sets the linking search range (None: one d_s per frame)",
        "m/s",
        0.0,
        lo_open=True,
    )
    widen_steps: int = _opt(
        3,
        "times the intruder search window is doubled after a failed search before the whole "
        "frame is searched",
        "1",
        0,
        12,
    )
    reacquire_s: float = _opt(
        0.5, "while the intruder is lost, search the whole frame at most this often", "s", 0.0
    )
    converge_px: float = _opt(
        0.25,
        "a fit started at the prediction samples the rays again only if it moved more than this",
        "px",
        0.0,
    )
    fast_max_shift_d: float = _opt(
        0.125,
        "largest distance from the prediction of a fit kept without a window search",
        "d_l",
        0.0,
        1.0,
    )
    max_transmission: float = _opt(
        0.2,
        "largest fraction of the backlight an opaque bead's interior lets through (black glass ~0; "
        "dense overlaps of transparent-bead rims 0.3 and more)",
        "1",
        0.0,
        1.0,
        lo_open=True,
    )
    size_tolerance: float = _opt(
        0.2, "largest relative difference between a fitted and the nominal diameter", "1", 0.0, 1.0
    )


@dataclass(frozen=True)
class LinesSettings:
    n_frames: int = _opt(1000, "frames averaged for the mean lines", "frames", 1)
    water_grey_level: float | None = _opt(
        None, "grey level highlighting the water surface (None: automatic)", "grey", 0, 65535
    )
    bed_grey_level: float | None = _opt(
        None,
        "grey level below which beads are in enduring contact (None: automatic)",
        "grey",
        0,
        65535,
    )
    bed_occupancy: float = _opt(
        0.5,
        "automatic bed grey level: time fraction of bead cover at the bed line",
        "1",
        0.0,
        1.0,
        lo_open=True,
    )
    n_blocks: int = _opt(8, "blocks of the frame sample for the bed line's row_std", "1", 1, 1000)
    bed_definition: str = _opt(
        "half-solid-fraction",
        "bed line: where the time-averaged solid fraction falls to half its bulk value (the "
        "half-absorbance level of the time-averaged log image), or the thesis' enduring-contact "
        "limit (the grey level of bed_occupancy on the mean image)",
        choices=("half-solid-fraction", "enduring-contact"),
    )


@dataclass(frozen=True)
class VelocitySettings:
    pairs: int | None = _opt(
        2000,
        "frame pairs per gap, start frames spread over the recording (0 or None: every frame)",
        "pairs",
        0,
    )
    min_pairs_gap: int = _opt(8, "frame pairs a gap > 1 needs to measure a row", "pairs", 1)
    fit_min_depth_ds: float = _opt(
        0.5, "shallowest depth of the exponential fit, below the bed line", "d_s", 0.0
    )
    win_size_px: int = _opt(16, "Lucas-Kanade window size", "px", 3, 256)
    vector_position: str = _opt(
        "feature",
        "where a vector is placed: at its feature, or its LK window's gradient-weighted centroid",
        choices=("feature", "window-centroid"),
    )
    pyramid_levels: int = _opt(3, "pyramid levels of the Lucas-Kanade tracker", "1", 0, 8)
    grid_step_px: float = _opt(2.0, "interpolation grid step", "px", 0.1, 1000, lo_open=True)
    gaps: list[int] | None = _opt(
        None,
        "frame gaps for multi-gap optical flow (None: 1, 2, 4, ... chosen per depth)",
        "frames",
    )
    max_corners: int = _opt(20000, "good features to track per frame (Shi-Tomasi)", "1", 1)
    quality_level: float = _opt(0.01, "Shi-Tomasi quality level", "1", 0.0, 1.0, lo_open=True)
    min_distance_px: float = _opt(4.0, "minimum distance between features", "px", 0.0)
    fb_max_px: float = _opt(
        0.3, "forward-backward error limit of a vector", "px", 0.0, lo_open=True
    )
    max_velocity_m_s: float | None = _opt(
        None, "physical maximum grain velocity (None: one d_s per frame)", "m/s", 0.0, lo_open=True
    )
    kernel_sigma_px: float | None = _opt(
        None, "Gaussian interpolation kernel width (None: d_s / 8)", "px", 0.0, lo_open=True
    )
    isolated_radius_px: float | None = _opt(
        None,
        "radius of the isolated-feature and deviation filters (None: d_s)",
        "px",
        0.0,
        lo_open=True,
    )
    isolated_min_neighbours: int = _opt(3, "fewer neighbours within the radius: isolated", "1", 0)
    deviation_tolerance: float = _opt(
        3.0, "reject vectors deviating from the local mean by more than this many std", "1", 0.0
    )
    min_displacement_px: float = _opt(
        0.1, "smallest trusted mean row displacement over a frame gap", "px", 0.0
    )
    max_shear_px: float = _opt(
        0.5, "largest displacement difference across an LK window + d_s over a gap", "px", 0.0
    )
    max_gap: int | None = _opt(
        None, "largest frame gap of multi-gap flow (None: from the length)", "frames", 1
    )
    row_trim: float = _opt(
        0.25,
        "share of a row's grid cells cut at each end of the trimmed mean that gives its velocity "
        "(0.25: the interquartile mean)",
        "1",
        0.0,
        0.49,
    )
    min_vectors_row: int = _opt(20, "vectors a profile row needs to be usable", "1", 1)
    mu_s: float = _opt(
        0.35, "mu(I) static friction coefficient (Maurin et al. 2016)", "1", 0.0, 5.0
    )
    mu_2: float = _opt(
        0.97, "mu(I) limiting friction coefficient (Maurin et al. 2016)", "1", 0.0, 5.0
    )
    I_0: float = _opt(0.69, "mu(I) reference inertial number (Maurin et al. 2016)", "1", 0.0, 100.0)


@dataclass(frozen=True)
class StatsSettings:
    """Trajectory statistics (``flume.statistics.analysis``). A window left out (None) scales with the recording:
    the rules are in the ``flume.statistics.windows`` docstring and the values used go to ``summary.json``."""

    position_step_s: float | None = _opt(
        None,
        "time step at which positions are analysed (None: max_position_step_s where the "
        "recording is long enough, else the step that keeps the positions the slope fit needs)",
        "s",
        0.0,
        1e6,
        lo_open=True,
    )
    max_position_step_s: float = _opt(
        0.5, "the automatic display step's upper bound (thesis IV.6)", "s", 0.0, 1e6, lo_open=True
    )
    tan_alpha_rel_tol: float = _opt(
        0.01,
        "relative error of tan(alpha) the automatic step is sized for (sets the rise positions)",
        "1",
        0.0,
        0.5,
        lo_open=True,
    )
    approach_window_s: float | None = _opt(
        None,
        "window of the rescaled approach z(t) - z(t_end) (None: min(60 s, twice the rise))",
        "s",
        0.0,
        lo_open=True,
    )
    initial_window_s: float | None = _opt(
        None,
        "initial depth = median depth over this first part of the trajectory "
        "(None: min(2 s, half the plateau))",
        "s",
        0.0,
        lo_open=True,
    )
    bed_reach_tol_ds: float | None = _opt(
        None,
        "the centre has reached the bed line when less than this below it "
        "(None: 3 x the position noise of the mean over one display step)",
        "d_s",
        0.0,
    )
    plateau_min_rise_ds: float = _opt(
        0.5, "a rise after the plateau is fitted only if z rises by at least this much", "d_s", 0.0
    )
    fit_min_points: int = _opt(
        5, "fewest positions any statistic (slope, initial depth, approach) rests on", "1", 3
    )
    msd_tau_edges_s: list[float] | None = _opt(
        None,
        "lag-time range edges of the MSD log-log slopes (None: decades from the display step "
        "to span / msd_min_independent)",
        "s",
    )
    msd_min_independent: float = _opt(
        10.0,
        "fewest independent displacements at an MSD lag for its slope to be reported",
        "1",
        2.0,
    )
    depth_window_ds: list[float] | None = _opt(
        None,
        "initial-depth window [min, max] for campaign t_end statistics (None: by Shields)",
        "d_s",
    )

    def __post_init__(self) -> None:
        e = self.msd_tau_edges_s
        if e is not None and (len(e) < 2 or e[0] <= 0 or list(e) != sorted(set(e))):
            raise ConfigError(
                f"processing.stats.msd_tau_edges_s = {list(e)} [s]; expected at least 2 "
                "increasing positive lags, e.g. [0.5, 5.0, 50.0]"
            )
        w = self.depth_window_ds
        if w is not None and (len(w) != 2 or not w[0] < w[1]):
            raise ConfigError(
                f"processing.stats.depth_window_ds = {list(w)} [d_s]; expected [min, max] with "
                "min < max"
            )


@dataclass(frozen=True)
class ProcessingSettings:
    track: TrackSettings = field(default_factory=TrackSettings)
    lines: LinesSettings = field(default_factory=LinesSettings)
    velocity: VelocitySettings = field(default_factory=VelocitySettings)
    stats: StatsSettings = field(default_factory=StatsSettings)


@dataclass(frozen=True)
class Experiment:
    """One recording of one repetition: everything the processing needs to know about it."""

    name: str = _req("configuration and repetition, e.g. 'Sh1W1r2.5-rep3'")
    recording: RecordingSettings = _req("[recording] table")
    flume: FlumeSettings = _req("[flume] table")
    flow: FlowSettings = _req("[flow] table")
    grains: GrainSettings = _req("[grains] table")
    fluid: FluidSettings = field(default_factory=FluidSettings)
    processing: ProcessingSettings = field(default_factory=ProcessingSettings)
    #: the TOML file this was read from (None when built from a dict)
    path: Path | None = field(default=None, compare=False)

    @property
    def source_path(self) -> Path:
        """The frame source, resolved relative to the experiment file."""
        src = Path(self.recording.source).expanduser()
        if not src.is_absolute() and self.path is not None:
            src = self.path.parent / src
        return src

    @property
    def d_l_px(self) -> float:
        return self.grains.d_l_mm / self.recording.mm_per_px

    @property
    def d_s_px(self) -> float:
        return self.grains.d_s_mm / self.recording.mm_per_px

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-serialisable) of every resolved setting, defaults included."""
        d = dataclasses.asdict(self)
        d["path"] = str(self.path) if self.path is not None else None
        return d


# --------------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------------


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file.

    Parameters
    ----------
    path : str or Path
        The experiment file.

    Returns
    -------
    Experiment
        Frozen settings; ``exp.path`` is the absolute file path, and ``exp.source_path`` the frame
        source resolved relative to it.

    Raises
    ------
    FileNotFoundError
        If the file or its frame source does not exist.
    ConfigError
        For a syntax error, a missing or unknown key, a wrong type or a value out of range; the
        message names the file and the key.
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise FileNotFoundError(f"experiment file {path} does not exist")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    exp = experiment_from_dict(data, where=str(path))
    exp = dataclasses.replace(exp, path=path)
    src = exp.source_path
    if not _source_exists(src):
        raise FileNotFoundError(
            f"{path}: [recording] source = {exp.recording.source!r} resolves to {src}, which does not "
            "exist (expected an image folder, a glob, a multi-page TIFF or a video file)"
        )
    return exp


def _source_exists(src: Path) -> bool:
    if any(ch in str(src) for ch in "*?["):
        return any(src.parent.glob(src.name))
    return src.exists()


def experiment_from_dict(data: dict[str, Any], *, where: str = "<dict>") -> Experiment:
    """Build and validate an :class:`Experiment` from the parsed TOML content."""
    exp = _build(Experiment, data, where, "")
    _check_consistency(exp, where)
    return exp


def _build(cls: type, table: Any, where: str, prefix: str):
    label = prefix.rstrip(".") or "top level"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [{label}] must be a table, got {type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "path"}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(prefix + k for k in unknown)} in [{label}]; "
            f"expected one of: {', '.join(sorted(fields))}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        key = prefix + name
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(
                    f"{where}: missing required key {key!r} ({f.metadata.get('doc', '')})"
                )
            continue
        kwargs[name] = _coerce(table[name], hints[name], f, where, key)
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # a __post_init__ check knows the key, not the file
        raise ConfigError(f"{where}: {exc}") from None


def _coerce(value: Any, hint: Any, f: dataclasses.Field, where: str, key: str):
    meta = f.metadata
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        hint = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, where, key + ".")
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where}: {key}{unit} must be a list, got {value!r}")
        return [_coerce(v, args[0], f, where, f"{key}[{i}]") for i, v in enumerate(value)]
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: {key} must be a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ConfigError(f"{where}: {key} = {value!r}; expected one of {', '.join(choices)}")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: {key}{unit} must be a number, got {value!r}")
        if hint is int and not float(value).is_integer():
            raise ConfigError(f"{where}: {key}{unit} must be a whole number, got {value!r}")
        value = hint(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key}{unit} must be finite, got {value!r}")
        lo, hi = meta.get("min"), meta.get("max")
        if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
            op = ">" if meta.get("lo_open") else ">="
            raise ConfigError(f"{where}: {key} = {value}{unit} is out of range; expected {op} {lo}")
        if hi is not None and value > hi:
            raise ConfigError(f"{where}: {key} = {value}{unit} is out of range; expected <= {hi}")
        return value
    raise ConfigError(f"{where}: {key}: unsupported setting type {hint!r}")  # pragma: no cover


def _check_consistency(exp: Experiment, where: str) -> None:
    roi = exp.recording.roi
    if roi is not None:
        if len(roi) != 4 or roi[0] < 0 or roi[1] < 0 or roi[2] <= roi[0] or roi[3] <= roi[1]:
            raise ConfigError(
                f"{where}: recording.roi = {roi} [px]; expected [x0, y0, x1, y1] with 0 <= x0 < x1 and "
                "0 <= y0 < y1"
            )
    if exp.grains.rho_p <= exp.fluid.rho_f:
        raise ConfigError(
            f"{where}: grains.rho_p = {exp.grains.rho_p} kg/m^3 is not heavier than fluid.rho_f = "
            f"{exp.fluid.rho_f} kg/m^3; bedload needs grains denser than the fluid"
        )
    if exp.grains.d_l_mm < exp.grains.d_s_mm:
        warnings.warn(
            f"{where}: grains.d_l_mm = {exp.grains.d_l_mm} mm is smaller than d_s_mm = "
            f"{exp.grains.d_s_mm} mm: the intruder is smaller than the bed beads",
            UserWarning,
            stacklevel=3,
        )
    for key in ("d_s_mm", "d_l_mm"):
        size_px = getattr(exp.grains, key) / exp.recording.mm_per_px
        if size_px < 1.0:
            raise ConfigError(
                f"{where}: grains.{key} = {getattr(exp.grains, key)} mm is {size_px:.3g} px at "
                f"recording.mm_per_px = {exp.recording.mm_per_px} mm/px; expected a bead of at "
                "least a few pixels (a value in metres, or a scale in um/px?)"
            )
    if exp.grains.d_s_mm > exp.flume.width_mm:
        raise ConfigError(
            f"{where}: grains.d_s_mm = {exp.grains.d_s_mm} mm is wider than the flume "
            f"(flume.width_mm = {exp.flume.width_mm} mm)"
        )


def describe(cls: type = Experiment, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """Rows (key, unit, default, doc) describing every setting, for documentation and ``--help``."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name == "path":
            continue
        hint = hints[f.name]
        inner = [a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)]
        if dataclasses.is_dataclass(hint) or inner:
            rows.extend(
                describe(hint if dataclasses.is_dataclass(hint) else inner[0], f"{prefix}{f.name}.")
            )
            continue
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = "required"
        rows.append(
            (prefix + f.name, f.metadata.get("unit", ""), default, f.metadata.get("doc", ""))
        )
    return rows
