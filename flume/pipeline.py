"""The stages in order: prerequisites (``run_stage``), every stage (``process``), the ``demo``.

The stage order is resolved from the stages' ``NEEDS`` (:func:`resolve`); a stage never runs
another, the pipeline does. :func:`run_stage` runs a stage after those of its prerequisites whose
outputs are missing from the run directory (what a stage sub-command does).

``process`` runs lines -> track -> velocity -> numbers -> stats -> report on one experiment file and
writes one run directory. A stage that fails on bad input (no intruder, no usable profile, ...) does not
take the others down: its error is recorded in ``summary.json`` under ``stage_errors``, the stages that
need its output are skipped, and the run is marked ``"finished": false`` (exit status 1). A run whose
stages all succeeded is marked ``"finished": true`` last, which is what campaign resumption checks.
"""

from __future__ import annotations

import contextlib
import json
import logging
import signal
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from flume.config import Experiment, load_experiment
from flume.rundir import OutputExistsError, RunDir
from flume.stages import STAGES, needs_of

__all__ = [
    "DEMO_PRESET",
    "StageInterrupted",
    "demo",
    "demo_stats_settings",
    "format_demo",
    "process",
    "resolve",
    "run_stage",
]

log = logging.getLogger(__name__)
#: what the user should see of a run unless -q (kept stages): the progress log
progress_log = logging.getLogger("flume.progress")

#: the synthetic configuration the demo renders (thesis Table IV.1, high Shields number)
DEMO_PRESET = "Sh2W2r2.5"


def resolve(names: Iterable[str]) -> list[str]:
    """The stages ``names`` and every stage they need, directly or not, each after its needs.

    Among stages that do not depend on each other the order is that of the registry
    (:data:`flume.stages.STAGES`).

    Raises
    ------
    ValueError
        For an unknown stage name, or needs that form a cycle.
    """
    names = list(names)
    unknown = [n for n in names if n not in STAGES]
    if unknown:
        raise ValueError(
            f"unknown stage(s) {', '.join(unknown)}; expected one of {', '.join(STAGES)}"
        )
    wanted: set[str] = set()
    todo = list(names)
    while todo:
        name = todo.pop()
        if name not in wanted:
            wanted.add(name)
            todo.extend(STAGES[name].NEEDS)
    order: list[str] = []
    pending = [n for n in STAGES if n in wanted]
    while pending:
        ready = [n for n in pending if set(STAGES[n].NEEDS) <= set(order)]
        if not ready:
            raise ValueError(f"the needs of the stages {', '.join(pending)} form a cycle")
        order.append(ready[0])
        pending.remove(ready[0])
    return order


def _done(run_dir: RunDir, name: str) -> bool:
    # a table may have been written as Parquet in place of its CSV name
    return all(
        run_dir.table_exists(f) if f.endswith(".csv") else run_dir.exists(f)
        for f in STAGES[name].OUTPUTS
    )


def run_stage(
    exp: Experiment,
    run_dir: RunDir,
    name: str,
    *,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    **options: Any,
) -> dict[str, Any]:
    """Run the stage ``name``, after the prerequisites whose outputs are missing in ``run_dir``.

    Parameters
    ----------
    exp : Experiment
    run_dir : RunDir
    name : str
        A stage of :data:`flume.stages.STAGES`.
    force : bool
        Overwrite the stage's existing outputs (prerequisites run only where theirs are missing,
        and never overwrite).
    progress : bool
        Show progress bars.
    figures : bool
        Draw the stages' figures (False: ``--no-figures``, the tables only).
    **options
        Keyword arguments of the stage's ``run()``.

    Returns
    -------
    dict
        What the stage's ``run()`` returns.
    """
    for pre in resolve(needs_of(name, options)):
        if not _done(run_dir, pre):
            log.info("%s: running the %s stage first (%s needs it)", exp.name, pre, name)
            STAGES[pre].run(exp, run_dir, progress=progress, **_figure_option(pre, figures))
    return STAGES[name].run(
        exp, run_dir, force=force, progress=progress, **_figure_option(name, figures), **options
    )


def _figure_option(name: str, figures: bool) -> dict[str, bool]:
    """``figures=False`` for the stages that draw (numbers draws nothing)."""
    return {} if figures or name == "numbers" else {"figures": False}


class StageInterrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT during :func:`process`: the current stage was ended (it wrote nothing,
    every output being atomic); the message says what is finished and how to resume."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum


@contextlib.contextmanager
def _interruptible(state: dict[str, Any]):
    """SIGTERM (a batch system's wall time) and SIGINT raise :class:`StageInterrupted` in the
    main thread, so the stage under way ends through its ``finally`` clauses and atomic writers
    (no half file); the previous handlers come back afterwards. Outside the main thread (a
    campaign's worker thread) signals stay as they are."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise StageInterrupted(signal.Signals(signum).name, signum)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def _differences(recorded: Any, current: Any, where: str = "") -> list[str]:
    """The settings that differ between two experiment dicts, as ``key: old -> new``."""
    if isinstance(recorded, dict) and isinstance(current, dict):
        out: list[str] = []
        for k in sorted(set(recorded) | set(current)):
            key = f"{where}.{k}" if where else str(k)
            out += _differences(recorded.get(k), current.get(k), key)
        return out
    return [] if recorded == current else [f"{where}: {recorded!r} -> {current!r}"]


def _finished_stages(run: RunDir, exp: Experiment, force: bool) -> dict[str, str]:
    """The stages of an unfinished run that a new ``process`` keeps: outputs present, recorded in
    ``settings.json`` by the same experiment settings, and every stage they need kept too.
    Returns ``{stage: finished_at}``.

    Raises
    ------
    OutputExistsError
        If finished stages were run with other settings (each difference named) and ``force``
        is not set.
    """
    if force:
        return {}
    settings = run.read_json("settings.json", default={})
    recorded = settings.get("stages", {}) if isinstance(settings, dict) else {}
    finished = {n: recorded[n] for n in resolve(STAGES) if n in recorded and _done(run, n)}
    if not finished:
        return {}
    # JSON round trip: the recorded settings are what json made of exp.to_dict()
    current = json.loads(json.dumps(exp.to_dict(), default=str))
    diff = _differences(settings.get("experiment"), current)
    if diff:
        raise OutputExistsError(
            f"{run.path}: the finished stage(s) {', '.join(finished)} were run with other "
            f"settings ({'; '.join(diff[:8])}{'; ...' if len(diff) > 8 else ''}); use --force to "
            "process the recording again with the new ones, or choose another --out folder"
        )
    keep: dict[str, str] = {}
    for name in resolve(STAGES):
        if name in finished and all(n in keep for n in needs_of(name)):
            keep[name] = str(finished[name].get("finished_at", "?"))
    return keep


def process(
    experiment: str | Path | Experiment,
    out_dir: str | Path,
    *,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """Run every stage on one recording, resuming an unfinished run.

    A run directory that an interruption left unfinished is resumed: each stage whose outputs
    are there and whose recorded settings (``settings.json``) are those of ``experiment`` is
    kept, and said so; the others run. SIGTERM or SIGINT ends the current stage cleanly
    (:class:`StageInterrupted`, with what is finished and how to resume).

    Parameters
    ----------
    experiment : path or Experiment
        The experiment file (or loaded settings).
    out_dir : path
        The run directory.
    force : bool
        Overwrite results that exist already (every stage runs again).
    progress : bool
        Show progress bars.
    figures : bool
        Draw the stages' figures (False: ``--no-figures``).

    Returns
    -------
    dict
        The final ``summary.json`` content (``finished``, ``stage_errors``, ``stage_seconds``, ...).

    Raises
    ------
    OutputExistsError
        If the run directory holds a finished run, or finished stages run with other settings,
        and ``force`` is False.
    StageInterrupted
        On SIGTERM or SIGINT.
    """
    exp = experiment if isinstance(experiment, Experiment) else load_experiment(experiment)
    run = RunDir(out_dir)
    prior: dict[str, Any] = {}
    if not force and run.exists("summary.json"):
        prior = run.read_json("summary.json")
        if prior.get("finished"):
            raise OutputExistsError(
                f"{run.path} holds a finished run of {exp.name}; use --force to process it again"
            )
    keep = _finished_stages(run, exp, force)
    run.record_stage("process", {"force": force}, exp)
    if force and run.exists("summary.json"):
        run.write_json("summary.json", {})
    errors: dict[str, str] = {}
    warnings_: dict[str, str] = {
        k: v for k, v in prior.get("stage_warnings", {}).items() if k in keep
    }
    seconds: dict[str, float] = {
        k: v for k, v in prior.get("stage_seconds", {}).items() if k in keep
    }
    done: set[str] = set()
    for name, when in keep.items():
        progress_log.info("%s: %s kept (finished %s with the same settings)", exp.name, name, when)
        done.add(name)
    state: dict[str, Any] = {}
    try:
        with _interruptible(state):
            for name in resolve(STAGES):
                if name in keep:
                    continue
                missing = [n for n in needs_of(name) if n not in done]
                if missing:
                    errors[name] = f"skipped: needs {', '.join(missing)}"
                    continue
                state["stage"] = name
                t0 = time.perf_counter()
                try:
                    # a stage not recorded as finished may have left some outputs when it was
                    # interrupted: they are this run's own, rewritten
                    result = STAGES[name].run(
                        exp,
                        run,
                        force=force or bool(keep),
                        progress=progress,
                        **_figure_option(name, figures),
                    )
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
            state.pop("stage", None)
    except StageInterrupted as exc:
        stage = state.get("stage", "?")
        finished = [n for n in resolve(STAGES) if n in done]
        # what the finished stages said, for the resumed run's summary
        run.update_summary(
            {"stage_seconds": seconds, "stage_warnings": warnings_, "finished": False}
        )
        raise StageInterrupted(
            f"{exp.name}: {exc.args[0]} during the {stage} stage; it was stopped and wrote "
            f"nothing. Finished: {', '.join(finished) or 'none'}. Run the same command again "
            "to resume from there",
            exc.signum,
        ) from None
    entries = {
        "name": exp.name,
        "stage_seconds": seconds,
        "stage_errors": errors,
        "stage_warnings": warnings_,
        "finished": not errors,
    }
    run.update_summary(entries)
    # The report comes last so that it shows the final state of the run.
    from flume import report  # lazy: the report reads tables (pandas); the CLI starts without it

    try:
        report.write_run_report(run)
    except (ValueError, OSError, RuntimeError) as exc:
        log.error("%s: report failed: %s", exp.name, exc)
        errors["report"] = str(exc)
        return run.update_summary({"stage_errors": errors, "finished": False})
    return run.read_json("summary.json")


def demo_stats_settings(fps: float) -> str:
    """The ``[processing.stats]`` table of the demo (TOML text to append to its experiment
    file): a demo lasts seconds, not the tens of minutes of a real ascent, so the positions are
    analysed every 5 frames instead of the thesis' 0.5 s, and the plateau and the rise hold
    enough points.

    Parameters
    ----------
    fps : float
        Frame rate of the recording [frames/s].
    """
    return (
        "\n[processing.stats]\n"
        f"position_step_s = {5.0 / fps!r}\n"
        f"initial_window_s = {10.0 / fps!r}\n"
        "approach_window_s = 1.0\n"
    )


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
    import data_synthetic  # lazy: the renderer (0.4 s to import) serves only the demo

    out = Path(out_dir).expanduser().resolve()
    rec_dir = out / "recording"
    if rec_dir.exists() and any(rec_dir.iterdir()) and not force:
        raise OutputExistsError(f"{out} holds a previous demo; use --force to redo it")
    params = data_synthetic.preset(DEMO_PRESET, n_frames=n_frames, seed=seed)
    toml = data_synthetic.write_recording(params, rec_dir, fmt="png", progress=progress, force=True)
    with open(toml, "a", encoding="utf-8") as fh:
        fh.write(demo_stats_settings(params.fps))
    summary = process(toml, out / "run", force=True, progress=progress)
    result: dict[str, Any] = {"summary": summary, "run_dir": str(out / "run")}
    from model.intruder import predict_run  # lazy: model builds on flume; only the demo runs it

    pred = predict_run(
        out / "run", closure="rousseau", beta=0.9, out_dir=out / "run" / "model", force=True
    )
    result["model"] = {
        "closure": "rousseau",
        "beta": 0.9,
        "slope_dz_dx": pred.slope,
        "duration_s": pred.duration_s,
        "warnings": pred.warnings,
    }
    truth_params = out / "recording" / "truth" / "params.json"
    if truth_params.exists():
        result["truth"] = json.loads(truth_params.read_text(encoding="utf-8"))
    truth = out / "recording" / "truth" / "intruder.csv"
    import pandas as pd  # only the demo compares tables; the CLI starts without pandas

    if truth.exists() and (out / "run" / "intruder.csv").exists():
        measured = pd.read_csv(out / "run" / "intruder.csv")
        true = pd.read_csv(truth)
        merged = measured.merge(true, on="frame", suffixes=("", "_true"))
        err = ((merged.x_px - merged.x_px_true) ** 2 + (merged.y_px - merged.y_px_true) ** 2) ** 0.5
        result["intruder_median_error_px"] = float(err.median()) if len(err) else float("nan")
        result["intruder_frames_found"] = len(measured)
        result["frames"] = len(true)
    return result


def format_demo(result: dict[str, Any]) -> str:
    """The console summary of :func:`demo`."""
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
    if "model" in result:
        m = result["model"]
        lines.append(
            f"model ({m['closure']}, beta = {m['beta']:g}): slope dz/dx {m['slope_dz_dx']:.4g}, "
            f"{m['duration_s']:.4g} s to the bed line"
        )
    if s.get("stage_errors"):
        for stage, err in s["stage_errors"].items():
            lines.append(f"stage {stage}: {err}")
    lines.append("figures: " + str(Path(result["run_dir"]) / "figures"))
    lines.append("report:  " + str(Path(result["run_dir"]) / "report.html"))
    return "\n".join(lines)
