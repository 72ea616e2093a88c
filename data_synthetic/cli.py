"""Command line: ``python -m data_synthetic render|list``.

``render`` writes a synthetic recording (frames, ``experiment.toml``, ``truth/``) for a preset;
``list`` prints the presets and their parameters. Every SceneParams field can be overridden with
``--set FIELD=VALUE`` (units are those in the field name; ``list --fields`` documents them).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path

from .params import SceneParams
from .presets import list_presets, preset
from .writer import FORMATS, write_recording

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m data_synthetic",
        description="Render synthetic backlit flume recordings with exact ground truth.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser(
        "render",
        help="render a preset to frames + experiment.toml + truth/",
        description="Render a preset to OUT/: frames (PNG folder, multi-page TIFF or AVI), "
        "experiment.toml (loadable by flume.config.load_experiment) and truth/ (intruder.csv, "
        "beads.csv, lines.json, water_line_rows.npy, velocity_profile.csv, params.json).",
    )
    r.add_argument("--preset", required=True, help="preset name (see `list`), e.g. Sh2W2r2.5")
    r.add_argument(
        "--frames",
        type=int,
        default=None,
        help="number of frames [frames] (default: the preset's, 200)",
    )
    r.add_argument(
        "--seed",
        type=int,
        default=None,
        help="random seed of the bead population, waves and noise (default 0)",
    )
    r.add_argument(
        "--format",
        choices=FORMATS,
        default="png",
        help="png: frames/frame_000000.png ...; tiff: frames.tif (multi-page); "
        "avi: frames.avi (FFV1 lossless, 8-bit only)",
    )
    r.add_argument(
        "--out",
        required=True,
        type=Path,
        help="output folder (refused if not empty, unless --force)",
    )
    r.add_argument(
        "--flow",
        choices=("left-to-right", "right-to-left"),
        default=None,
        help="streamwise direction of the flow in the image",
    )
    r.add_argument(
        "--bit-depth",
        type=int,
        choices=(8, 16),
        default=None,
        help="bits per pixel of the frames [bit] (16: PNG or TIFF only)",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override any SceneParams field, e.g. --set u_b_m_s=0.03 "
        "--set noise_sigma_grey=1.5 (repeatable; `list --fields` shows them)",
    )
    r.add_argument("--force", action="store_true", help="overwrite a non-empty OUT folder")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    ls = sub.add_parser("list", help="list the presets with their parameters")
    ls.add_argument(
        "--fields",
        action="store_true",
        help="also document every SceneParams field with its unit and default",
    )
    return ap


def _convert(name: str, text: str, current):
    fields = {f.name: f for f in dataclasses.fields(SceneParams)}
    if name not in fields:
        raise ValueError(f"--set {name}={text}: unknown field; expected one of {sorted(fields)}")
    if text.lower() in ("none", "null"):
        return None
    typ = fields[name].type
    if isinstance(current, bool) or typ == "bool":
        if text.lower() in ("1", "true", "yes"):
            return True
        if text.lower() in ("0", "false", "no"):
            return False
        raise ValueError(f"--set {name}={text}: expected true or false")
    if isinstance(current, int) or typ.startswith("int"):
        return int(text)
    if isinstance(current, float) or typ.startswith("float"):
        return float(text)
    return text


def _render(args) -> int:
    over = {}
    if args.frames is not None:
        over["n_frames"] = args.frames
    if args.seed is not None:
        over["seed"] = args.seed
    if args.flow is not None:
        over["flow"] = args.flow
    if args.bit_depth is not None:
        over["bit_depth"] = args.bit_depth
    p = preset(args.preset)
    for item in args.set:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE")
        k, v = item.split("=", 1)
        over[k.strip()] = _convert(k.strip(), v.strip(), getattr(p, k.strip(), None))
    p = dataclasses.replace(p, **over)
    t0 = time.perf_counter()
    toml = write_recording(p, args.out, fmt=args.format, progress=not args.quiet, force=args.force)
    dt = time.perf_counter() - t0
    print(f"{p.n_frames} frames of {p.name} in {dt:.1f} s ({p.n_frames / dt:.0f} frames/s): {toml}")
    return 0


def _list(args) -> int:
    for name, desc in list_presets().items():
        print(f"{name:12s} {desc}")
    if args.fields:
        print("\nSceneParams fields (override with render --set FIELD=VALUE):")
        defaults = SceneParams()
        for name, (unit, doc) in SceneParams.field_docs().items():
            u = f" [{unit}]" if unit else ""
            print(f"  {name:28s} {doc}{u}; default {getattr(defaults, name)!r}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "render":
            return _render(args)
        return _list(args)
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
