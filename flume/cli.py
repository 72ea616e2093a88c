"""Command line: ``python -m flume <command> ...`` (also the ``flume`` console script).

The parser is thin: one sub-command per registered stage (:data:`flume.stages.STAGES`: the common
arguments, then the stage's own options), run through :func:`flume.pipeline.run_stage`, plus
``process``, ``demo``, ``campaign`` and ``settings``. Everything the command line does is also
callable from Python.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import sys
import warnings
from collections.abc import Sequence
from types import ModuleType

from flume import __version__, pipeline
from flume.config import describe, load_experiment
from flume.progress import show_progress_lines
from flume.rundir import RunDir
from flume.stages import STAGES

__all__ = ["add_stage_arguments", "build_parser", "main"]

EPILOG = """\
Coordinates: x_px, y_px are image columns and rows (rows downward) of the full frame; x_mm is
streamwise (positive downstream), z_mm upward from the flume bottom (recording.bottom_row) or from
the mean bed line, depth_mm = h_b - z. Run 'python -m flume settings' for every experiment-file key
with its unit and default.
"""


def add_stage_arguments(parser: argparse.ArgumentParser, *, out_required: bool = True) -> None:
    """The arguments every stage sub-command shares."""
    parser.add_argument("experiment", help="experiment description (TOML file, one recording)")
    parser.add_argument(
        "--out",
        required=out_required,
        metavar="RUN",
        help="run directory to write the results into (created if missing)",
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite results that exist already in RUN"
    )
    parser.add_argument(
        "--no-progress", action="store_true", help="do not show progress bars (tqdm)"
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="write the tables only, no figure"
    )
    parser.add_argument(
        "--bad-frames",
        choices=("fail", "skip"),
        default=None,
        help="an unreadable frame stops the run (fail) or is left out as a gap (skip; more than "
        "[recording] max_bad_fraction of the frames still fails); default: [recording] bad_frames",
    )


def _experiment(args: argparse.Namespace):
    """The experiment file of the command, with the command line's ``--bad-frames``."""
    exp = load_experiment(args.experiment)
    if getattr(args, "bad_frames", None):
        rec = dataclasses.replace(exp.recording, bad_frames=args.bad_frames)
        exp = dataclasses.replace(exp, recording=rec)
    return exp


def _settings_command(args: argparse.Namespace) -> int:
    if args.experiment:
        exp = load_experiment(args.experiment)
        print(json.dumps(exp.to_dict(), indent=2, default=str))
        return 0
    width = max(len(r[0]) for r in describe())
    for key, unit, default, doc in describe():
        unit = f"[{unit}]" if unit else ""
        print(f"{key:<{width}}  {unit:<10} default {default:<16} {doc}")
    return 0


def _stage_command(stage: ModuleType, args: argparse.Namespace) -> int:
    """Run one stage (and its missing prerequisites), print its summary; 1 on a partial result."""
    exp = _experiment(args)
    run_dir = RunDir(args.out)
    result = pipeline.run_stage(
        exp,
        run_dir,
        stage.NAME,
        force=args.force,
        progress=not args.no_progress,
        figures=not args.no_figures,
        **stage.options_from_args(args),
    )
    print(stage.console_summary(result, run_dir))
    return 1 if result.get("status") == "partial" else 0


def _process_command(args: argparse.Namespace) -> int:
    summary = pipeline.process(
        _experiment(args),
        args.out,
        force=args.force,
        progress=not args.no_progress,
        figures=not args.no_figures,
    )
    for stage, err in summary.get("stage_errors", {}).items():
        print(f"{stage}: {err}")
    print(f"run written to {args.out}" + ("" if summary["finished"] else " (partial: see above)"))
    return 0 if summary["finished"] else 1


def _demo_command(args: argparse.Namespace) -> int:
    result = pipeline.demo(
        args.out,
        n_frames=args.frames,
        seed=args.seed,
        force=args.force,
        progress=not args.no_progress,
    )
    print(pipeline.format_demo(result))
    return 0 if result["summary"].get("finished") else 1


def _parse_window(text: str) -> tuple[str, tuple[float, float]]:
    try:
        group, rng = text.split("=", 1)
        lo, hi = (float(v) for v in rng.split(":", 1))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"--depth-window {text!r}; expected GROUP=MIN:MAX in d_s, e.g. Sh1=1.5:2.5"
        ) from exc
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"--depth-window {text!r}: MIN must be below MAX")
    return group, (lo, hi)


def _campaign_command(args: argparse.Namespace) -> int:
    from flume import campaign  # lazy: the campaign (figures, Dask) loads only when it runs

    windows = dict(campaign.DEFAULT_DEPTH_WINDOWS_DS)
    windows.update(dict(args.depth_window or []))
    res = campaign.process_campaign(
        args.directory,
        args.out,
        jobs=args.jobs,
        force=args.force,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        depth_windows=windows,
    )
    lines = [
        f"campaign: {len(res.table)} finished repetitions ({len(res.processed)} processed now, "
        f"{len(res.skipped)} finished before) in {res.seconds:.1f} s",
        f"tables: {res.out_dir / 'campaign.csv'}, {res.out_dir / 'configurations.csv'}",
        f"report: {res.report}",
    ]
    if res.failed:
        lines.append(f"{len(res.failed)} recording(s) FAILED:")
        lines += [f"  {name}: {why}" for name, why in res.failed.items()]
    print("\n".join(lines))
    return 1 if res.failed else 0


def _add_campaign(sub) -> None:
    """``python -m flume campaign DIR --out OUT [-j N] [--force] [--scheduler ADDR]``."""
    p = sub.add_parser(
        "campaign",
        help="process every repetition of a campaign (in parallel) and aggregate the statistics",
        description=(
            "Process every experiment file of DIR (*.toml, */*.toml or a campaign.csv table) that "
            "has no finished run in OUT/runs/<name>/ yet, then write OUT/campaign.csv (one row per "
            "repetition), OUT/configurations.csv (per configuration: tan(alpha) mean/min/max/std, "
            "t_end mean/min/max over repetitions in the initial-depth window), figures and "
            "OUT/report.html. Exit status 1 if any recording failed (named at the end)."
        ),
    )
    p.add_argument("directory", metavar="DIR", help="campaign folder or campaign.csv table")
    p.add_argument("--out", required=True, metavar="OUT", help="campaign output folder")
    p.add_argument(
        "-j",
        "--jobs",
        type=int,
        default=1,
        help="local worker processes (default 1; one recording per process)",
    )
    p.add_argument("--force", action="store_true", help="redo recordings whose run is finished")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask distributed scheduler address, e.g. tcp://host:8786 (pip install .[dask]; "
        "workers must share the file system)",
    )
    p.add_argument(
        "--depth-window",
        action="append",
        type=_parse_window,
        metavar="GROUP=MIN:MAX",
        help="initial-depth window in d_s below the bed line for the t_end statistics "
        "of a Shields level (default Sh1=1.5:2.5, Sh2=2.5:3.5); repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show progress bars")
    p.set_defaults(func=_campaign_command)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flume",
        description=(
            "Process backlit flume recordings of a large intruder segregating in bedload "
            "transport: detection and tracking, water and bed lines, granular velocity profile, "
            "flow numbers, segregation statistics, campaigns."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="only errors")
    parser.set_defaults(func=None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser(
        "process",
        help="run every stage (lines, track, velocity, numbers, stats, report) on one recording",
        description="Run every stage on one recording and write one run directory.",
    )
    add_stage_arguments(p)
    p.set_defaults(func=_process_command)
    d = sub.add_parser(
        "demo",
        help="render a short synthetic recording and run the whole toolkit on it",
        description=(
            f"Render a synthetic recording (preset {pipeline.DEMO_PRESET}, thesis Table IV.1) with "
            "exact ground truth, process it, run the intruder model, and print a summary against "
            "the truth."
        ),
    )
    d.add_argument("--out", default="flume-demo", help="output folder (default: ./flume-demo)")
    d.add_argument("--frames", type=int, default=450, help="frames to render (default 450)")
    d.add_argument("--seed", type=int, default=0, help="random seed of the rendering (default 0)")
    d.add_argument("--force", action="store_true", help="overwrite a previous demo in --out")
    d.add_argument("--no-progress", action="store_true", help="do not show progress bars")
    d.set_defaults(func=_demo_command)
    for stage in STAGES.values():
        p = sub.add_parser(stage.NAME, help=stage.HELP, description=stage.DESCRIPTION)
        add_stage_arguments(p)
        stage.add_arguments(p)
        p.set_defaults(func=functools.partial(_stage_command, stage))
    _add_campaign(sub)
    p = sub.add_parser(
        "settings",
        help="list every experiment-file key with unit and default, or show a file's resolved settings",
    )
    p.add_argument("experiment", nargs="?", help="experiment file to validate and show resolved")
    p.set_defaults(func=_settings_command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 success, 1 partial result, 2 error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = (
        logging.ERROR
        if args.quiet
        else (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose + 1, 2)]
    )
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.captureWarnings(True)
    # off a terminal, progress is one log line per 10 % of a step; -q silences it with the bars
    show_progress_lines(not args.quiet)
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
    if args.func is None:
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            if args.quiet:
                warnings.simplefilter("ignore")
            return int(args.func(args) or 0)
    except pipeline.StageInterrupted as exc:
        print(f"interrupted: {exc.args[0]}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print(
            "interrupted; finished outputs are kept, unfinished ones were not written",
            file=sys.stderr,
        )
        return 130
    except (ValueError, OSError, ImportError) as exc:  # ImportError: an optional extra missing
        if args.verbose >= 2:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
