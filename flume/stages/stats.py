"""The ``stats`` stage: statistics of the intruder trajectory (:func:`flume.statistics.analysis.analyse_trajectory`)
-> ``trajectory.csv``, ``msd.csv``, ``approach.csv``, the figures and ``summary.json``.

A run whose track stage found no intruder ends here with :class:`flume.statistics.analysis.NoIntruderError`, one
sentence saying where the track stage looked (frames, ROI, source); the outputs of the stages that
need no intruder (lines, velocity, numbers) are not touched.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING, Any

from flume.jsonsafe import sanitize_json
from flume.lines_json import LINES_FILE, read_lines

if TYPE_CHECKING:
    import pandas as pd

    from flume.config import Experiment
    from flume.rundir import RunDir

NAME = "stats"
NEEDS: tuple[str, ...] = ("lines", "track", "velocity")
OUTPUTS: tuple[str, ...] = ("trajectory.csv", "msd.csv", "approach.csv")
HELP = "trajectory statistics: t_end, plateau, tan(alpha), MSD, rescaled approach"
DESCRIPTION = (
    "Read RUN/intruder.csv, lines.json and summary.json; write trajectory.csv (display-step "
    "positions, s and mm), msd.csv (tau in s, MSD in mm^2), approach.csv, figures, and merge "
    "the statistics into summary.json. The display step and the time windows scale with the "
    "recording unless set; summary.json reports the values used and warns where a number rests "
    "on too few positions. Tunables: [processing.stats] of the experiment file."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``python -m flume stats EXPERIMENT.toml --out RUN`` has only the common arguments."""


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {}


def _read_optional_csv(path) -> pd.DataFrame | None:
    import pandas as pd  # the stage table stays light: pandas loads when the stage runs

    return pd.read_csv(path) if path.is_file() else None


def _recording_extent(exp: Experiment) -> tuple[int | None, int | None]:
    """(number of frames, frame width in px) of the recording, None where it cannot be opened."""
    try:
        from flume.io import (
            open_recording,  # lazy: OpenCV and tifffile load when the stage reads frames
        )

        with open_recording(exp) as rec:
            return len(rec), int(rec.frame_shape[1])
    except (OSError, ValueError):  # the statistics do not need the frames, only their count
        return None, None


def _where_searched(exp: Experiment, n_frames: int | None, every: int) -> str:
    roi = exp.recording.roi
    frames = (
        f"{n_frames} frames (0-{n_frames - 1}{f', every {every}' if every > 1 else ''})"
        if n_frames
        else "the frames"
    )
    where = f"ROI {list(roi)} px" if roi is not None else "ROI: the whole frame"
    return f"{frames} of {exp.source_path}, {where}"


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """The ``stats`` stage: read intruder.csv, lines.json, summary.json; write statistics.

    Writes ``trajectory.csv`` (display-step positions with plateau / fit flags), ``msd.csv``,
    ``approach.csv``, the per-run figures (unless ``figures=False``, e.g. for a quick notebook
    pass) and merges the statistics into ``summary.json``. ``velocity_profile.csv`` (the regime
    at the initial depth) and ``numbers.json`` (figure annotations) are used when present.

    Raises
    ------
    FileNotFoundError
        If ``intruder.csv`` or ``lines.json`` is missing.
    flume.statistics.analysis.NoIntruderError
        If ``intruder.csv`` holds no position (the track stage found no intruder), saying where
        the track stage looked.
    ValueError
        If an input is of another layout (columns, keys), naming the file.
    flume.rundir.OutputExistsError
        If the outputs exist and ``force`` is False.
    """
    import pandas as pd  # the stage table stays light: pandas loads when the stage runs

    from flume.plots import statistics as plots_stats  # lazy: matplotlib loads when the stage draws
    from flume.statistics.analysis import (  # lazy: the stage table stays light; the algorithm loads when the stage runs
        SUMMARY_KEYS,
        NoIntruderError,
        analyse_trajectory,
        roi_x_mm,
    )

    root = run_dir.path
    intruder_path = run_dir.require("intruder.csv", "track")
    run_dir.check_writable(OUTPUTS, force=force)
    lines = read_lines(run_dir.require(LINES_FILE, "lines"))
    summary = run_dir.read_json("summary.json", default={})
    if not isinstance(summary, dict):
        raise ValueError(
            f"{root / 'summary.json'}: expected a JSON object, got {type(summary).__name__} "
            "(a run directory of another layout?)"
        )
    profile = _read_optional_csv(root / "velocity_profile.csv")
    try:
        intruder = pd.read_csv(intruder_path)
    except pd.errors.EmptyDataError:
        intruder = pd.DataFrame()
    settings = run_dir.read_json("settings.json", default={})
    track_opts = ((settings.get("stages") or {}).get("track") or {}).get("options") or {}
    every = int(track_opts.get("every") or exp.processing.track.every)
    n_frames, width = _recording_extent(exp)
    try:
        an = analyse_trajectory(
            intruder,
            lines,
            summary,
            exp,
            profile=profile,
            first_frame=0,
            last_frame=None if n_frames is None else n_frames - every,
            roi_x=roi_x_mm(exp, width),
        )
    except NoIntruderError:
        raise NoIntruderError(
            f"no intruder found: the track stage searched {_where_searched(exp, n_frames, every)} "
            f"for an opaque disc of d_l = {exp.grains.d_l_mm} mm and wrote an empty "
            f"{intruder_path.name}"
        ) from None
    run_dir.write_csv("trajectory.csv", an.positions)
    run_dir.write_csv("msd.csv", an.msd)
    run_dir.write_csv("approach.csv", an.approach)
    numbers = run_dir.read_json("numbers.json", default={})
    if figures:
        plots_stats.run_figures(run_dir.figures_dir, intruder, an, summary, exp, numbers=numbers)
    run_dir.update_summary(an.summary)
    resolved = {
        k: an.summary[k]
        for k in (
            "position_step_s",
            "initial_window_s",
            "approach_window_s",
            "msd_tau_edges_s",
            "bed_reach_tol_mm",
        )
    }
    run_dir.record_stage(
        "stats", {**dataclasses.asdict(exp.processing.stats), "resolved": resolved}, exp
    )
    out = {k: an.summary.get(k) for k in (*SUMMARY_KEYS, "position_step_s")}
    out["warnings"] = list(an.warnings)
    return out


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    r = sanitize_json(result)

    def f(key: str, unit: str = "") -> str:
        v = r.get(key)
        return "–" if v is None else (f"{v:.4g}{unit}" if isinstance(v, float) else f"{v}{unit}")

    lines = [
        f"t_end {f('t_end_s', ' s')} ({r.get('end_reason')}), plateau end "
        f"{f('plateau_end_s', ' s')}, tan(alpha) {f('tan_alpha')} ± {f('tan_alpha_se')}, "
        f"initial depth {f('initial_depth_ds', ' d_s')}, display step {f('position_step_s', ' s')}"
        f" -> {run_dir.path / 'summary.json'}"
    ]
    if r.get("warnings"):
        lines.append(
            f"{len(r['warnings'])} warning(s), logged above and kept in summary.json stats_warnings"
        )
    return "\n".join(lines)
