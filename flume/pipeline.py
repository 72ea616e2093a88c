"""Every stage in order (``process``) and the end-to-end demonstration (``demo``).

``process`` runs lines -> track -> velocity -> numbers -> stats -> report on one experiment file and
writes one run directory. A stage that fails on bad input (no intruder, no usable profile, ...) does not
take the others down: its error is recorded in ``summary.json`` under ``stage_errors``, the stages that
need its output are skipped, and the run is marked ``"finished": false`` (exit status 1). A run whose
stages all succeeded is marked ``"finished": true`` last, which is what campaign resumption checks.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from flume.config import Experiment, load_experiment
from flume.rundir import OutputExistsError, RunDir

__all__ = ["DEMO_PRESET", "add_cli", "demo", "process"]

log = logging.getLogger(__name__)

#: the synthetic configuration the demo renders (thesis Table IV.1, high Shields number)
DEMO_PRESET = "Sh2W2r2.5"


def _stages(
    progress: bool,
) -> list[tuple[str, tuple[str, ...], Callable[[Experiment, RunDir, bool], Any]]]:
    """(name, stages it needs, callable) in processing order."""
    from flume import hydraulics, lines, profile, stats, track

    return [
        ("lines", (), lambda e, r, f: lines.run(e, r, force=f, progress=progress)),
        ("track", ("lines",), lambda e, r, f: track.run(e, r, force=f, progress=progress)),
        ("velocity", ("lines",), lambda e, r, f: profile.run(e, r, force=f, progress=progress)),
        ("numbers", ("lines",), lambda e, r, f: hydraulics.run(e, r, force=f)),
        ("stats", ("track", "velocity"), lambda e, r, f: stats.run(e, r, force=f)),
    ]


def process(
    experiment: str | Path | Experiment,
    out_dir: str | Path,
    *,
    force: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every stage on one recording.

    Parameters
    ----------
    experiment : path or Experiment
        The experiment file (or loaded settings).
    out_dir : path
        The run directory.
    force : bool
        Overwrite results that exist already.
    progress : bool
        Show progress bars.

    Returns
    -------
    dict
        The final ``summary.json`` content (``finished``, ``stage_errors``, ``stage_seconds``, ...).

    Raises
    ------
    OutputExistsError
        If the run directory holds a finished run and ``force`` is False.
    """
    exp = experiment if isinstance(experiment, Experiment) else load_experiment(experiment)
    run = RunDir(out_dir)
    if not force and run.exists("summary.json"):
        prior = run.read_json("summary.json")
        if prior.get("finished"):
            raise OutputExistsError(
                f"{run.path} holds a finished run of {exp.name}; use --force to process it again"
            )
    run.record_stage("process", {"force": force}, exp)
    if force and run.exists("summary.json"):
        run.write_json("summary.json", {})
    errors: dict[str, str] = {}
    warnings_: dict[str, str] = {}
    seconds: dict[str, float] = {}
    done: set[str] = set()
    for name, needs, func in _stages(progress):
        missing = [n for n in needs if n not in done]
        if missing:
            errors[name] = f"skipped: needs {', '.join(missing)}"
            continue
        t0 = time.perf_counter()
        try:
            result = func(exp, run, force)
        except OutputExistsError:
            raise
        except (ValueError, OSError, RuntimeError) as exc:
            log.error("%s: stage %s failed: %s", exp.name, name, exc)
            errors[name] = str(exc)
            continue
        seconds[name] = round(time.perf_counter() - t0, 3)
        if isinstance(result, dict) and result.get("status") == "partial":
            warnings_[name] = str(result.get("message", "partial result"))
        done.add(name)
    entries = {
        "name": exp.name,
        "stage_seconds": seconds,
        "stage_errors": errors,
        "stage_warnings": warnings_,
        "finished": not errors,
    }
    run.update_summary(entries)
    # The report comes last so that it shows the final state of the run.
    from flume import report

    try:
        report.write_run_report(run)
    except (ValueError, OSError, RuntimeError) as exc:
        log.error("%s: report failed: %s", exp.name, exc)
        errors["report"] = str(exc)
        return run.update_summary({"stage_errors": errors, "finished": False})
    return run.read_json("summary.json")


def demo(
    out_dir: str | Path = "flume-demo",
    *,
    n_frames: int = 450,
    seed: int = 0,
    force: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Render a short synthetic recording, process it and run the model: the toolkit end to end.

    Writes ``OUT/recording/`` (frames, experiment.toml, truth/), ``OUT/run/`` (the run directory) and
    ``OUT/run/model/`` (the model prediction). Returns a dict of the main results with their truth.
    """
    import pandas as pd

    import data_synthetic

    out = Path(out_dir).expanduser().resolve()
    rec_dir = out / "recording"
    if rec_dir.exists() and any(rec_dir.iterdir()) and not force:
        raise OutputExistsError(f"{out} holds a previous demo; use --force to redo it")
    params = data_synthetic.preset(DEMO_PRESET, n_frames=n_frames, seed=seed)
    toml = data_synthetic.write_recording(params, rec_dir, fmt="png", progress=progress, force=True)
    # The demo lasts seconds, not the tens of minutes of a real ascent: analyse the positions every
    # 5 frames instead of the thesis' 0.5 s, so that the plateau and the rise hold enough points.
    with open(toml, "a", encoding="utf-8") as fh:
        fh.write(
            "\n[processing.stats]\n"
            f"position_step_s = {5.0 / params.fps!r}\n"
            f"initial_window_s = {10.0 / params.fps!r}\n"
            "approach_window_s = 1.0\n"
        )
    summary = process(toml, out / "run", force=True, progress=progress)
    result: dict[str, Any] = {"summary": summary, "run_dir": str(out / "run")}
    try:
        from model import cli as model_cli

        status = model_cli.main(
            [
                "predict",
                str(out / "run"),
                "--closure",
                "rousseau",
                "--beta",
                "0.9",
                "--out",
                str(out / "run" / "model"),
                "--force",
            ]
        )
        result["model_status"] = status
    except ModuleNotFoundError:  # pragma: no cover - model not installed
        result["model_status"] = None
    truth_params = out / "recording" / "truth" / "params.json"
    if truth_params.exists():
        result["truth"] = json.loads(truth_params.read_text(encoding="utf-8"))
    truth = out / "recording" / "truth" / "intruder.csv"
    if truth.exists() and (out / "run" / "intruder.csv").exists():
        measured = pd.read_csv(out / "run" / "intruder.csv")
        true = pd.read_csv(truth)
        merged = measured.merge(true, on="frame", suffixes=("", "_true"))
        err = ((merged.x_px - merged.x_px_true) ** 2 + (merged.y_px - merged.y_px_true) ** 2) ** 0.5
        result["intruder_median_error_px"] = float(err.median()) if len(err) else float("nan")
        result["intruder_frames_found"] = len(measured)
        result["frames"] = len(true)
    return result


def _format_demo(result: dict[str, Any]) -> str:
    s = result["summary"]
    lines = [f"run directory: {result['run_dir']}"]
    if "intruder_frames_found" in result:
        lines.append(
            f"intruder found in {result['intruder_frames_found']}/{result['frames']} frames, "
            f"median centre error {result['intruder_median_error_px']:.3f} px against the truth"
        )
    truth = result.get("truth", {})

    def vs(key: str) -> str:
        return f" (truth {truth[key]:.4g})" if key in truth else ""

    fit = s.get("velocity_fit") or {}
    if fit:
        lines.append(
            f"velocity profile: u_b = {fit.get('u_b_m_s', float('nan')):.4g} m/s{vs('u_b_m_s')}, "
            f"lambda = {fit.get('lambda_mm', float('nan')):.3g} mm{vs('lambda_mm')}"
        )
    if s.get("tan_alpha") is not None:
        lines.append(f"rise slope tan(alpha): {s['tan_alpha']:.4g}{vs('tan_alpha')}")
    if s.get("t_end_s") is not None:
        lines.append(f"t_end: {s['t_end_s']:.4g} s")
    if s.get("stage_errors"):
        for stage, err in s["stage_errors"].items():
            lines.append(f"stage {stage}: {err}")
    lines.append("figures: " + str(Path(result["run_dir"]) / "figures"))
    lines.append("report:  " + str(Path(result["run_dir"]) / "report.html"))
    return "\n".join(lines)


def _process_command(args: argparse.Namespace) -> int:
    summary = process(args.experiment, args.out, force=args.force, progress=not args.no_progress)
    for stage, err in summary.get("stage_errors", {}).items():
        print(f"{stage}: {err}")
    print(f"run written to {args.out}" + ("" if summary["finished"] else " (partial: see above)"))
    return 0 if summary["finished"] else 1


def _demo_command(args: argparse.Namespace) -> int:
    result = demo(
        args.out,
        n_frames=args.frames,
        seed=args.seed,
        force=args.force,
        progress=not args.no_progress,
    )
    print(_format_demo(result))
    return 0 if result["summary"].get("finished") else 1


def add_cli(subparsers) -> None:
    from flume.cli import add_stage_arguments

    p = subparsers.add_parser(
        "process",
        help="run every stage (lines, track, velocity, numbers, stats, report) on one recording",
        description="Run every stage on one recording and write one run directory.",
    )
    add_stage_arguments(p)
    p.set_defaults(func=_process_command)

    d = subparsers.add_parser(
        "demo",
        help="render a short synthetic recording and run the whole toolkit on it",
        description=(
            f"Render a synthetic recording (preset {DEMO_PRESET}, thesis Table IV.1) with exact ground "
            "truth, process it, run the intruder model, and print a summary against the truth."
        ),
    )
    d.add_argument("--out", default="flume-demo", help="output folder (default: ./flume-demo)")
    d.add_argument("--frames", type=int, default=450, help="frames to render (default 450)")
    d.add_argument("--seed", type=int, default=0, help="random seed of the rendering (default 0)")
    d.add_argument("--force", action="store_true", help="overwrite a previous demo in --out")
    d.add_argument("--no-progress", action="store_true", help="do not show progress bars")
    d.set_defaults(func=_demo_command)
