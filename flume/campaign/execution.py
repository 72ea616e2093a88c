"""Execution of a campaign: every recording without a finished run, over local worker processes
or a Dask distributed cluster, then the tables, figures and report.

``process_campaign`` processes every recording that has no finished run yet into
``OUT/runs/<name>/`` (resumable; ``force`` redoes them), then writes ``OUT/campaign.csv`` (one row
per repetition), ``OUT/configurations.csv`` (aggregates per configuration),
``OUT/campaign_summary.json``, the campaign figures and ``OUT/report.html``. A broken experiment
file or a failing recording does not stop the others: it is reported by name in
``CampaignResult.failed``.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
import warnings
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import pandas as pd

from flume import pipeline, report
from flume.campaign.aggregate import (
    DEFAULT_DEPTH_WINDOWS_DS,
    aggregate,
    campaign_table,
    overall_slope,
)
from flume.campaign.discovery import discover
from flume.plots import campaign as plots_campaign
from flume.progress import progress_bar
from flume.rundir import read_json, write_csv, write_json

__all__ = ["CampaignResult", "process_campaign"]

log = logging.getLogger(__name__)


@dataclass
class CampaignResult:
    """What :func:`process_campaign` did and produced."""

    out_dir: Path
    table: pd.DataFrame  # one row per finished repetition (campaign.csv)
    aggregates: pd.DataFrame  # one row per configuration (configurations.csv)
    summary: dict[str, Any]  # campaign_summary.json
    processed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # finished before, not redone
    failed: dict[str, str] = field(default_factory=dict)  # name -> reason
    figures: list[Path] = field(default_factory=list)
    report: Path | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed


def _is_finished(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a finished run (a broken ``summary.json`` is unfinished: redone)."""
    try:
        return bool(read_json(run_dir / "summary.json", default={}).get("finished"))
    except (ValueError, OSError):
        return False


def _process_one(exp_path: str, run_dir: str, force: bool) -> dict[str, Any]:
    """Worker entry point (module level so that it pickles): one recording, errors caught."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            summary = pipeline.process(exp_path, run_dir, force=force, progress=False)
    except Exception as exc:  # reported by name at the end; the other recordings go on
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "seconds": time.perf_counter() - t0,
        }
    errors = summary.get("stage_errors") or {}
    ok = bool(summary.get("finished"))
    err = "; ".join(f"{k}: {v}" for k, v in errors.items()) if not ok else None
    return {
        "ok": ok,
        "error": err or (None if ok else "run not finished"),
        "seconds": time.perf_counter() - t0,
    }


def _worker_init() -> None:
    """One OpenCV thread per worker process: the processes are the parallelism (no oversubscription)."""
    cv2.setNumThreads(1)


def _run_local(
    tasks: list[tuple[str, str, str, bool]], jobs: int, progress: bool
) -> dict[str, dict]:
    results: dict[str, dict] = {}
    bar = _bar(len(tasks), progress)
    if jobs <= 1:
        for name, exp_path, run_dir, force in tasks:
            results[name] = _process_one(exp_path, run_dir, force)
            bar.update(1)
    else:
        # Fresh worker processes (forkserver / spawn), never a fork of a parent that may hold
        # OpenCV or BLAS threads: forking those can deadlock a worker.
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        with ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=_worker_init
        ) as pool:
            futs = {pool.submit(_process_one, p, r, f): n for n, p, r, f in tasks}
            for fut in as_completed(futs):
                name = futs[fut]
                try:
                    results[name] = fut.result()
                except Exception as exc:  # a crashed worker process (e.g. killed by the OOM killer)
                    results[name] = {"ok": False, "error": f"worker failed: {exc!r}", "seconds": 0}
                bar.update(1)
    bar.close()
    return results


def _import_dask():
    """Dask's client, imported only for ``--scheduler``: it is an optional dependency."""
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:
        raise ImportError(
            "--scheduler needs the optional Dask dependency: pip install .[dask] "
            "(or pip install 'dask[distributed]')"
        ) from exc
    return Client, dask_completed


def _run_dask(tasks, scheduler: str, progress: bool) -> dict[str, dict]:
    Client, dask_completed = _import_dask()
    results: dict[str, dict] = {}
    bar = _bar(len(tasks), progress)
    # The workers must see the same paths (shared file system), as on a lab cluster.
    with Client(scheduler) as client:
        futs = {
            client.submit(_process_one, p, r, f, pure=False, key=f"flume-{n}"): n
            for n, p, r, f in tasks
        }
        for fut in dask_completed(list(futs)):
            name = futs[fut]
            try:
                results[name] = fut.result()
            except Exception as exc:
                results[name] = {"ok": False, "error": f"dask task failed: {exc!r}", "seconds": 0}
            bar.update(1)
    bar.close()
    return results


def _bar(total: int, progress: bool):
    return progress_bar(None, total, progress, "recordings", unit="rec")


def process_campaign(
    directory: str | Path,
    out: str | Path,
    *,
    jobs: int = 1,
    force: bool = False,
    scheduler: str | None = None,
    progress: bool = True,
    depth_windows: Mapping[str, tuple[float, float]] | None = None,
) -> CampaignResult:
    """Process every recording of a campaign that has no finished run, then aggregate.

    Parameters
    ----------
    directory : path
        Campaign folder or table (see :func:`discover`).
    out : path
        Output folder: ``runs/<name>/`` per repetition, plus the campaign tables, figures, report.
    jobs : int
        Local worker processes (ignored with ``scheduler``).
    force : bool
        Redo runs that are finished already.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); needs ``pip install .[dask]``
        and a file system shared with the workers.
    progress : bool
        Progress bar over recordings.
    depth_windows : mapping, optional
        Initial-depth windows (d_s) for t_end by Shields level; default :data:`DEFAULT_DEPTH_WINDOWS_DS`.

    Returns
    -------
    CampaignResult
    """
    if jobs < 1:
        raise ValueError(f"jobs = {jobs}; expected >= 1 worker process")
    if scheduler:
        _import_dask()  # fail before any work if the extra is missing
    t0 = time.perf_counter()
    out = Path(out).expanduser().resolve()
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    entries = discover(directory)
    failed: dict[str, str] = {e.name: e.error for e in entries if e.error}
    valid = [e for e in entries if not e.error]
    tasks, skipped = [], []
    for e in valid:
        rd = runs / e.name
        if _is_finished(rd) and not force:
            skipped.append(e.name)
            continue
        # an unfinished run is redone from scratch: nothing finished is lost, nothing half-done kept
        tasks.append((e.name, str(e.path), str(rd), True if rd.exists() else force))
    log.info(
        "campaign %s: %d to process, %d finished already, %d unusable",
        directory,
        len(tasks),
        len(skipped),
        len(failed),
    )
    if tasks:
        results = (
            _run_dask(tasks, scheduler, progress)
            if scheduler
            else _run_local(tasks, jobs, progress)
        )
    else:
        results = {}
    for name, res in results.items():
        if not res["ok"]:
            failed[name] = res["error"]
    processed = [n for n, r in results.items() if r["ok"]]

    table = campaign_table([e for e in valid if _is_finished(runs / e.name)], runs)
    agg = aggregate(table, depth_windows=depth_windows)
    summary = {
        "campaign": str(Path(directory).expanduser().resolve()),
        "n_entries": len(entries),
        "n_finished": len(table),
        "processed": processed,
        "skipped_finished": skipped,
        "failed": failed,
        "jobs": jobs,
        "scheduler": scheduler,
        "depth_windows_ds": {
            k: list(v) for k, v in (depth_windows or DEFAULT_DEPTH_WINDOWS_DS).items()
        },
        "linear_trajectories": overall_slope(table),
        "processing_seconds": {n: round(r["seconds"], 3) for n, r in results.items()},
    }
    write_csv(out / "campaign.csv", table)
    write_csv(out / "configurations.csv", agg)
    result = CampaignResult(out, table, agg, summary, processed, skipped, failed)
    if len(table):
        result.figures = plots_campaign.campaign_figures(
            out / "figures", table, agg, runs, summary["linear_trajectories"]
        )
    result.seconds = time.perf_counter() - t0
    summary["total_seconds"] = round(result.seconds, 3)
    write_json(out / "campaign_summary.json", summary)
    result.report = report.write_campaign_report(out)
    return result
