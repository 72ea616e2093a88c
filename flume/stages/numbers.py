"""The ``numbers`` stage: the flow numbers of an experiment (:func:`flume.hydraulics.flow_numbers`)
-> ``numbers.json``. The water depth comes from ``lines.json`` (the ``lines`` stage) unless given.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from flume.hydraulics import flow_numbers
from flume.lines_json import LINES_FILE, read_lines
from flume.material import Material

if TYPE_CHECKING:
    from flume.config import Experiment
    from flume.rundir import RunDir

NAME = "numbers"
NEEDS: tuple[str, ...] = ("lines",)
OUTPUTS: tuple[str, ...] = ("numbers.json",)
HELP = "flow numbers (U_w, R_hb, Re, Fr, Rouse, Shields) -> numbers.json"
DESCRIPTION = (
    "Compute the hydraulic numbers of thesis IV.4 / appendix C, write numbers.json "
    "in the run directory and print it. The water depth comes from lines.json (detected first "
    "if missing) unless --water-depth-mm is given."
)


def needs(options: dict[str, Any]) -> tuple[str, ...]:
    """The stages whose outputs :func:`run` reads with these options: none with a given depth."""
    return () if options.get("water_depth_mm") is not None else NEEDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m flume numbers EXPERIMENT.toml --out RUN``."""
    parser.add_argument("--water-depth-mm", type=float, default=None, help="water depth h_w [mm]")
    parser.add_argument(
        "--water-depth-std-mm", type=float, default=None, help="standard deviation of h_w [mm]"
    )


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "water_depth_mm": args.water_depth_mm,
        "water_depth_std_mm": args.water_depth_std_mm,
    }


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    water_depth_mm: float | None = None,
    water_depth_std_mm: float | None = None,
    force: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """The ``numbers`` stage: compute the flow numbers and write ``numbers.json``.

    Parameters
    ----------
    exp : Experiment
        The experiment (discharge, width, slope, grains, fluid).
    run_dir : RunDir
        The run directory.
    water_depth_mm : float, optional
        Water depth h_w [mm]; by default ``h_w_mm`` (and ``h_w_std_mm``) of ``lines.json``.
    water_depth_std_mm : float, optional
        Standard deviation of h_w [mm] when ``water_depth_mm`` is given.
    force : bool
        Overwrite an existing ``numbers.json``.
    progress : bool
        Unused (the stage is instantaneous); part of the stage interface.

    Returns
    -------
    dict
        The content of ``numbers.json``.

    Raises
    ------
    FileNotFoundError
        If ``water_depth_mm`` is not given and ``lines.json`` is missing.
    """
    run_dir.check_writable(OUTPUTS, force=force)
    if water_depth_mm is None:
        lines = read_lines(run_dir.require(LINES_FILE, "lines"))
        h_mm, std_mm, source = lines.h_w_mm, lines.h_w_std_mm, lines.source
    else:
        h_mm, std_mm, source = float(water_depth_mm), water_depth_std_mm, "option water_depth_mm"
    nums = flow_numbers(
        exp.flow.water_discharge_m3_s,
        h_mm * 1e-3,
        exp.flume.width_m,
        exp.flume.slope,
        Material.from_experiment(exp),
        water_depth_std_m=None if std_mm is None else std_mm * 1e-3,
    )
    out = nums.to_dict()
    out["water_depth_source"] = source
    run_dir.write_json("numbers.json", out)
    run_dir.record_stage("numbers", {"water_depth_mm": h_mm, "water_depth_std_mm": std_mm}, exp)
    return out


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    return json.dumps(result, indent=2)
