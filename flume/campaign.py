"""A campaign of repetitions: discovery, parallel processing, aggregation (thesis IV.4, IV.6, IV.7).

A campaign is a folder of experiment files, one per repetition, whose ``name`` gives the
configuration and the repetition (``Sh1W1r2.5-rep3``: Shields level 1, width level 1, size ratio
2.5, repetition 3; thesis Table IV.1). ``*.toml`` in the folder and ``*/*.toml`` one level below are
found; alternatively a ``campaign.csv`` table (columns ``experiment`` and optionally
``configuration``, ``repetition``; paths relative to the table) lists them explicitly.

``process_campaign`` processes every recording that has no finished run yet into
``OUT/runs/<name>/`` (resumable; ``force`` redoes them), in parallel over local processes or on a
Dask distributed cluster, then writes ``OUT/campaign.csv`` (one row per repetition),
``OUT/configurations.csv`` (aggregates per configuration), ``OUT/campaign_summary.json``, the
campaign figures and ``OUT/report.html``. A broken experiment file or a failing recording does not
stop the others: it is reported by name in ``CampaignResult.failed``.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import re
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "DEFAULT_DEPTH_WINDOWS_DS",
    "CampaignEntry",
    "CampaignResult",
    "aggregate",
    "campaign_table",
    "discover",
    "overall_slope",
    "parse_configuration",
    "parse_name",
    "process_campaign",
]

log = logging.getLogger(__name__)

#: initial-depth windows (in d_s below the bed line) for the t_end statistics, by Shields level
#: (thesis IV.7.1, figure IV.8); overridden by ``[processing.stats] depth_window_ds`` or the caller
DEFAULT_DEPTH_WINDOWS_DS: dict[str, tuple[float, float]] = {"Sh1": (1.5, 2.5), "Sh2": (2.5, 3.5)}
#: a fitted rise counts as a linear trajectory (figure IV.10) above this r^2
LINEAR_R2_MIN = 0.9

_NAME_RE = re.compile(
    r"^(?P<configuration>.+?)[-_ .]*rep(?:etition)?[-_ ]?(?P<repetition>\d+)$", re.IGNORECASE
)
_CONFIG_RE = re.compile(r"Sh(?P<sh>\d+)\s*W(?P<w>\d+)\s*r(?P<r>\d+(?:\.\d+)?)", re.IGNORECASE)


def parse_name(name: str) -> tuple[str, int]:
    """Configuration and repetition from an experiment name such as ``Sh1W1r2.5-rep3``.

    Raises
    ------
    ValueError
        If the name does not end with ``rep<N>`` (also ``-rep3``, ``_rep3``, ``repetition3``).
    """
    m = _NAME_RE.match(name.strip())
    if not m or not m.group("configuration"):
        raise ValueError(
            f"experiment name {name!r} does not give configuration and repetition; expected e.g. "
            "'Sh1W1r2.5-rep3' (or list the files in a campaign.csv with columns experiment, "
            "configuration, repetition)"
        )
    return m.group("configuration"), int(m.group("repetition"))


def parse_configuration(configuration: str) -> dict[str, Any]:
    """``Sh<i>W<j>r<ratio>`` -> ``{"shields_group": "Sh<i>", "width_group": "W<j>", "r_nominal": r}``.

    Unknown patterns give None values (the configuration is still used as a label).
    """
    m = _CONFIG_RE.search(configuration)
    if not m:
        return {"shields_group": None, "width_group": None, "r_nominal": None}
    return {
        "shields_group": f"Sh{m.group('sh')}",
        "width_group": f"W{m.group('w')}",
        "r_nominal": float(m.group("r")),
    }


@dataclass(frozen=True)
class CampaignEntry:
    """One repetition of the campaign (``error`` set when its experiment file is unusable)."""

    path: Path
    name: str
    configuration: str | None = None
    repetition: int | None = None
    error: str | None = None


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


# --------------------------------------------------------------------------------------------------
# Discovery
# --------------------------------------------------------------------------------------------------


def _entry_from_file(
    path: Path, configuration: str | None = None, repetition: int | None = None
) -> CampaignEntry:
    from flume.config import load_experiment

    fallback = path.parent.name if path.stem in ("experiment", "exp") else path.stem
    try:
        exp = load_experiment(path)
    except Exception as exc:  # any unusable file is reported by name, never fatal to the campaign
        return CampaignEntry(
            path, fallback, configuration, repetition, f"{type(exc).__name__}: {exc}"
        )
    name = exp.name
    try:
        if configuration is None or repetition is None:
            c, r = parse_name(name)
            configuration = configuration if configuration is not None else c
            repetition = repetition if repetition is not None else r
    except ValueError as exc:
        return CampaignEntry(path, name, configuration, repetition, str(exc))
    return CampaignEntry(path, name, configuration, int(repetition))


def _read_table(table: Path) -> list[CampaignEntry]:
    df = pd.read_csv(table)
    if "experiment" not in df.columns:
        raise ValueError(
            f"{table}: a campaign table needs a column 'experiment' (got {list(df.columns)})"
        )
    out = []
    for _, row in df.iterrows():
        p = Path(str(row["experiment"])).expanduser()
        p = p if p.is_absolute() else table.parent / p
        conf = row.get("configuration")
        rep = row.get("repetition")
        out.append(
            _entry_from_file(
                p.resolve(),
                None
                if conf is None or (isinstance(conf, float) and math.isnan(conf))
                else str(conf),
                None if rep is None or (isinstance(rep, float) and math.isnan(rep)) else int(rep),
            )
        )
    return out


def discover(directory: str | Path) -> list[CampaignEntry]:
    """The repetitions of a campaign folder (or of an explicit ``campaign.csv`` table).

    Parameters
    ----------
    directory : path
        A folder holding ``*.toml`` (or ``*/*.toml``) experiment files or a ``campaign.csv``; or the
        path of such a CSV table.

    Returns
    -------
    list of CampaignEntry
        Sorted by configuration and repetition; unusable files are entries with ``error`` set.
        Duplicate names are errors on every entry but the first.

    Raises
    ------
    FileNotFoundError
        If the folder does not exist or holds no experiment file.
    """
    d = Path(directory).expanduser().resolve()
    if d.is_file() and d.suffix.lower() == ".csv":
        entries = _read_table(d)
    elif d.is_dir() and (d / "campaign.csv").is_file():
        entries = _read_table(d / "campaign.csv")
    elif d.is_dir():
        files = sorted(set(d.glob("*.toml")) | set(d.glob("*/*.toml")))
        entries = [_entry_from_file(p) for p in files]
    else:
        raise FileNotFoundError(f"campaign folder {d} does not exist")
    if not entries:
        raise FileNotFoundError(
            f"{d}: no experiment file found (expected *.toml or */*.toml, or a campaign.csv table)"
        )
    seen: dict[str, Path] = {}
    checked = []
    for e in entries:
        if e.error is None and e.name in seen:
            e = CampaignEntry(
                e.path,
                e.name,
                e.configuration,
                e.repetition,
                f"duplicate experiment name {e.name!r} (also in {seen[e.name]})",
            )
        elif e.error is None:
            seen[e.name] = e.path
        checked.append(e)
    return sorted(checked, key=lambda e: (e.configuration or "~", e.repetition or 0, e.name))


# --------------------------------------------------------------------------------------------------
# Processing
# --------------------------------------------------------------------------------------------------


def _is_finished(run_dir: Path) -> bool:
    f = run_dir / "summary.json"
    if not f.is_file():
        return False
    try:
        from flume.rundir import read_json

        return bool(read_json(f).get("finished"))
    except (ValueError, OSError):
        return False


def _process_one(exp_path: str, run_dir: str, force: bool) -> dict[str, Any]:
    """Worker entry point (module level so that it pickles): one recording, errors caught."""
    import warnings

    from flume import pipeline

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
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - OpenCV is a dependency
        pass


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


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(total: int, progress: bool):
    if not progress:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="recordings", unit="rec")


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
    from flume.rundir import write_csv, write_json

    write_csv(out / "campaign.csv", table)
    write_csv(out / "configurations.csv", agg)
    result = CampaignResult(out, table, agg, summary, processed, skipped, failed)
    if len(table):
        from flume.plots import campaign as plots_campaign

        result.figures = plots_campaign.campaign_figures(
            out / "figures", table, agg, runs, summary["linear_trajectories"]
        )
    result.seconds = time.perf_counter() - t0
    summary["total_seconds"] = round(result.seconds, 3)
    write_json(out / "campaign_summary.json", summary)
    from flume import report

    result.report = report.write_campaign_report(out)
    return result


# --------------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------------


def _read_json_or_empty(path: Path) -> dict[str, Any]:
    from flume.rundir import read_json

    return read_json(path) if path.is_file() else {}


def campaign_table(entries: list[CampaignEntry], runs_dir: Path) -> pd.DataFrame:
    """One row per repetition from the finished run directories ``runs_dir/<name>/``.

    Columns: identity (``name, configuration, repetition, shields_group, width_group``), the
    configuration (``r, d_s_mm, d_l_mm, W_ds``), the flow numbers (``Shields, sigma_Shields, Re,
    Fr, Rouse, U_w_m_s, h_w_mm``), the trajectory statistics (``initial_depth_mm,
    initial_depth_ds, initial_regime, t_end_s, reached_bed_line, end_reason, plateau_end_s,
    tan_alpha, tan_alpha_se, tan_alpha_r2, msd_slope_<lo>_<hi>s``), the velocity fit
    (``u_b_m_s, lambda_mm``), the repetition's own depth window if its experiment file sets one
    (``depth_window_lo_ds, depth_window_hi_ds``) and ``run_dir`` (relative to the campaign output).
    """
    from flume.config import load_experiment

    rows = []
    for e in entries:
        rd = runs_dir / e.name
        s = _read_json_or_empty(rd / "summary.json")
        num = _read_json_or_empty(rd / "numbers.json")
        lines = _read_json_or_empty(rd / "lines.json")
        exp = load_experiment(e.path)
        g = exp.grains
        win = exp.processing.stats.depth_window_ds
        row: dict[str, Any] = {
            "name": e.name,
            "configuration": e.configuration,
            "repetition": e.repetition,
            **{
                k: v
                for k, v in parse_configuration(e.configuration or "").items()
                if k != "r_nominal"
            },
            "r": g.size_ratio,
            "d_s_mm": g.d_s_mm,
            "d_l_mm": g.d_l_mm,
            "W_ds": exp.flume.width_mm / g.d_s_mm,
            "Shields": num.get("Shields"),
            "sigma_Shields": num.get("sigma_Shields"),
            "Re": num.get("Re"),
            "Fr": num.get("Fr"),
            "Rouse": num.get("Rouse"),
            "U_w_m_s": num.get("U_w"),
            "h_w_mm": lines.get("h_w_mm"),
            "h_b_mm": lines.get("h_b_mm"),
        }
        for k in (
            "initial_depth_mm",
            "initial_depth_ds",
            "initial_regime",
            "t_end_s",
            "reached_bed_line",
            "end_reason",
            "plateau_end_s",
            "tan_alpha",
            "tan_alpha_se",
            "tan_alpha_r2",
            "segregation_time_s",
        ):
            row[k] = s.get(k)
        for m in s.get("msd") or []:
            row[f"msd_slope_{m['tau_min_s']:g}_{m['tau_max_s']:g}s"] = m.get("slope")
        vf = s.get("velocity_fit") or {}
        row["u_b_m_s"] = vf.get("u_b_m_s")
        row["lambda_mm"] = vf.get("lambda_mm")
        row["depth_window_lo_ds"] = win[0] if win else None
        row["depth_window_hi_ds"] = win[1] if win else None
        row["run_dir"] = f"runs/{e.name}"
        rows.append(row)
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    num_cols = [
        "Shields",
        "sigma_Shields",
        "Re",
        "Fr",
        "Rouse",
        "U_w_m_s",
        "h_w_mm",
        "h_b_mm",
        "initial_depth_mm",
        "initial_depth_ds",
        "t_end_s",
        "plateau_end_s",
        "tan_alpha",
        "tan_alpha_se",
        "tan_alpha_r2",
        "u_b_m_s",
        "lambda_mm",
        "depth_window_lo_ds",
        "depth_window_hi_ds",
        "segregation_time_s",
    ]
    num_cols += [c for c in df.columns if c.startswith("msd_slope_")]
    for c in num_cols:
        df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


def _window_for(row: pd.Series, windows: Mapping[str, tuple[float, float]]):
    lo, hi = row.get("depth_window_lo_ds"), row.get("depth_window_hi_ds")
    if lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi):
        return float(lo), float(hi)
    w = windows.get(row.get("shields_group")) if row.get("shields_group") else None
    return (float(w[0]), float(w[1])) if w else None


def aggregate(
    campaign_df: pd.DataFrame,
    *,
    depth_windows: Mapping[str, tuple[float, float]] | None = None,
) -> pd.DataFrame:
    """Per-configuration statistics over the repetitions (figures IV.8, IV.9).

    Parameters
    ----------
    campaign_df : DataFrame
        :func:`campaign_table` output (one row per repetition).
    depth_windows : mapping, optional
        ``{shields_group: (min_ds, max_ds)}`` initial-depth windows (d_s below the bed line) of the
        repetitions counted in the t_end statistics; a repetition's own
        ``[processing.stats] depth_window_ds`` wins. A configuration without a window uses all of
        its repetitions. Default :data:`DEFAULT_DEPTH_WINDOWS_DS`.

    Returns
    -------
    DataFrame
        One row per configuration: ``configuration, shields_group, width_group, r, W_ds,
        Shields_mean, n_repetitions``; the slope over repetitions with a fitted rise
        ``n_slopes, tan_alpha_mean, tan_alpha_min, tan_alpha_max, tan_alpha_std``; t_end over the
        repetitions that reached the bed line with an initial depth inside the window
        ``depth_window_ds, n_t_end, t_end_mean_s, t_end_min_s, t_end_max_s``.
    """
    windows = dict(DEFAULT_DEPTH_WINDOWS_DS if depth_windows is None else depth_windows)
    cols = [
        "configuration",
        "shields_group",
        "width_group",
        "r",
        "W_ds",
        "Shields_mean",
        "n_repetitions",
        "n_slopes",
        "tan_alpha_mean",
        "tan_alpha_min",
        "tan_alpha_max",
        "tan_alpha_std",
        "depth_window_ds",
        "n_t_end",
        "t_end_mean_s",
        "t_end_min_s",
        "t_end_max_s",
    ]
    if campaign_df is None or campaign_df.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for conf, g in campaign_df.groupby("configuration", sort=True):
        slopes = g["tan_alpha"].dropna()
        win = _window_for(g.iloc[0], windows)
        reached = g[g["reached_bed_line"].astype(bool)]
        if win is not None:
            d = reached["initial_depth_ds"]
            reached = reached[(d >= win[0]) & (d <= win[1])]
        te = reached["t_end_s"].dropna()
        rows.append(
            {
                "configuration": conf,
                "shields_group": g["shields_group"].iloc[0],
                "width_group": g["width_group"].iloc[0],
                "r": float(g["r"].mean()),
                "W_ds": float(g["W_ds"].mean()),
                "Shields_mean": float(g["Shields"].mean())
                if g["Shields"].notna().any()
                else math.nan,
                "n_repetitions": len(g),
                "n_slopes": len(slopes),
                "tan_alpha_mean": slopes.mean() if len(slopes) else math.nan,
                "tan_alpha_min": slopes.min() if len(slopes) else math.nan,
                "tan_alpha_max": slopes.max() if len(slopes) else math.nan,
                "tan_alpha_std": slopes.std(ddof=1) if len(slopes) > 1 else math.nan,
                "depth_window_ds": f"{win[0]:g}-{win[1]:g}" if win else "all",
                "n_t_end": len(te),
                "t_end_mean_s": te.mean() if len(te) else math.nan,
                "t_end_min_s": te.min() if len(te) else math.nan,
                "t_end_max_s": te.max() if len(te) else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=cols).sort_values(["shields_group", "r"], na_position="last")


def overall_slope(campaign_df: pd.DataFrame, *, r2_min: float = LINEAR_R2_MIN) -> dict[str, Any]:
    """Mean slope and standard deviation over every linear trajectory (figure IV.10).

    A trajectory is linear when its rise was fitted with r^2 >= ``r2_min``.
    """
    if campaign_df is None or campaign_df.empty or "tan_alpha" not in campaign_df:
        return {
            "n": 0,
            "tan_alpha_mean": None,
            "tan_alpha_std": None,
            "alpha_deg": None,
            "r2_min": r2_min,
            "names": [],
        }
    lin = campaign_df[(campaign_df["tan_alpha"].notna()) & (campaign_df["tan_alpha_r2"] >= r2_min)]
    mean = float(lin["tan_alpha"].mean()) if len(lin) else None
    return {
        "n": len(lin),
        "tan_alpha_mean": mean,
        "tan_alpha_std": float(lin["tan_alpha"].std(ddof=1)) if len(lin) > 1 else None,
        "alpha_deg": math.degrees(math.atan(mean)) if mean is not None else None,
        "r2_min": r2_min,
        "names": list(lin["name"]),
    }


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------
