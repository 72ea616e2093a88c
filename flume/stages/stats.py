"""The ``stats`` stage: statistics of the intruder trajectory (:func:`flume.stats.analyse_trajectory`)
-> ``trajectory.csv``, ``msd.csv``, ``approach.csv``, the figures and ``summary.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

import pandas as pd

from flume.config import Experiment
from flume.plots import stats as plots_stats
from flume.rundir import RunDir, sanitize_json
from flume.stats import OUTPUT_FILES, analyse_trajectory

NAME = "stats"
NEEDS: tuple[str, ...] = ("lines", "track", "velocity")
OUTPUTS: tuple[str, ...] = OUTPUT_FILES
HELP = "trajectory statistics: t_end, plateau, tan(alpha), MSD, rescaled approach"
DESCRIPTION = (
    "Read RUN/intruder.csv, lines.json and summary.json; write trajectory.csv (display-step "
    "positions, s and mm), msd.csv (tau in s, MSD in mm^2), approach.csv, figures, and merge "
    "the statistics into summary.json. Tunables: [processing.stats] of the experiment file."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``python -m flume stats EXPERIMENT.toml --out RUN`` has only the common arguments."""


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {}


def _read_optional_csv(path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.is_file() else None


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
    flume.rundir.OutputExistsError
        If the outputs exist and ``force`` is False.
    """
    root = run_dir.path
    intruder_path = run_dir.require("intruder.csv", "track")
    run_dir.check_writable(OUTPUT_FILES, force=force)
    run_dir.require("lines.json", "lines")
    lines = run_dir.read_json("lines.json")
    summary = run_dir.read_json("summary.json", default={})
    profile = _read_optional_csv(root / "velocity_profile.csv")
    intruder = pd.read_csv(intruder_path)
    tracks_last = None
    if (root / "tracks.csv").is_file():
        tracks_last = int(pd.read_csv(root / "tracks.csv", usecols=["frame"])["frame"].max())
    an = analyse_trajectory(intruder, lines, summary, exp, profile=profile, last_frame=tracks_last)
    run_dir.write_csv("trajectory.csv", an.positions)
    run_dir.write_csv("msd.csv", an.msd)
    run_dir.write_csv("approach.csv", an.approach)
    numbers = run_dir.read_json("numbers.json", default={})
    if figures:
        plots_stats.run_figures(
            run_dir.figures_dir, intruder, an, lines, summary, exp, numbers=numbers
        )
    run_dir.update_summary(an.summary)
    run_dir.record_stage("stats", dataclasses.asdict(exp.processing.stats), exp)
    return {
        k: an.summary[k]
        for k in (
            "t_end_s",
            "reached_bed_line",
            "plateau_end_s",
            "tan_alpha",
            "tan_alpha_se",
            "initial_depth_ds",
        )
    }


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    return json.dumps(sanitize_json(result), indent=2)
