"""Command line: ``python -m flume <command> ...`` (also the ``flume`` console script).

The parser is thin: each stage module registers its own sub-command (``add_cli``) and does its work
through the library functions, so everything the command line does is also callable from Python.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings
from collections.abc import Sequence

from flume import __version__

__all__ = ["add_stage_arguments", "build_parser", "main"]

#: modules registering a sub-command, in the order shown by ``--help``
STAGE_MODULES = (
    "flume.pipeline",
    "flume.track",
    "flume.lines",
    "flume.profile",
    "flume.hydraulics",
    "flume.stats",
    "flume.campaign",
)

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


def _settings_command(args: argparse.Namespace) -> int:
    from flume.config import describe, load_experiment

    if args.experiment:
        import json

        exp = load_experiment(args.experiment)
        print(json.dumps(exp.to_dict(), indent=2, default=str))
        return 0
    width = max(len(r[0]) for r in describe())
    for key, unit, default, doc in describe():
        unit = f"[{unit}]" if unit else ""
        print(f"{key:<{width}}  {unit:<10} default {default:<16} {doc}")
    return 0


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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in STAGE_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a stage not installed in this build
            if exc.name != name:
                raise
            continue
        module.add_cli(sub)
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
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            if args.quiet:
                warnings.simplefilter("ignore")
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(
            "interrupted; finished outputs are kept, unfinished ones were not written",
            file=sys.stderr,
        )
        return 130
    except (ValueError, OSError) as exc:
        if args.verbose >= 2:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
