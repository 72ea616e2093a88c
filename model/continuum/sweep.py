"""Parameter sweeps of the continuum models: N_s (thesis III.7) and r (III.8), in parallel.

>>> from model.continuum.sweep import SWEEPS
>>> SWEEPS["Ns"], SWEEPS["r"]
((0.5, 1.0, 1.5, 2.0), (1.25, 1.5, 1.75, 2.0, 2.25))

:func:`run_sweep` runs one model per value in a process pool (one process per core by default),
each worker writing its run's files into ``OUT/<kind>_<value>/`` (figures of single runs only on
request, since drawing costs more than solving); the parent writes ``OUT/sweep_<kind>.csv`` (one
row per run: value, a1, b, phi_max_final, z_c_final, mass_error, wall_s) and the combined figure
``OUT/figures/sweep_<kind>`` (z_c(t~) and the final profiles, as III.7 and III.8).
The N_s sweep runs at r = 1.5, the r sweep at N_s = 1; both with ``rousseau`` by default (the
closure of III.4.3-III.4.4).
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm.auto import tqdm

from flume.rundir import RunDir
from model.closures import ContinuumParameters
from model.continuum.outputs import OUTPUT_FILES, ContinuumResult, write_results
from model.continuum.setup import ContinuumConfig
from model.continuum.solvers import run_continuum

__all__ = ["SWEEPS", "SWEEP_BASE", "run_sweep", "sweep_configs"]

#: the values of the thesis' sweeps
SWEEPS: dict[str, tuple[float, ...]] = {
    "Ns": (0.5, 1.0, 1.5, 2.0),
    "r": (1.25, 1.5, 1.75, 2.0, 2.25),
}
#: the fixed parameter of each sweep (III.7: r = 1.5; III.8: N_s = 1)
SWEEP_BASE: dict[str, dict[str, float]] = {"Ns": {"r": 1.5}, "r": {"Ns": 1.0}}


def sweep_configs(
    kind: str, values: Sequence[float] | None = None, base: ContinuumConfig | None = None
) -> list[ContinuumConfig]:
    """One configuration per value of the sweep ``kind`` ("Ns" or "r")."""
    if kind not in SWEEPS:
        raise ValueError(f"unknown sweep {kind!r}; expected one of {', '.join(SWEEPS)}")
    base = ContinuumConfig() if base is None else base
    vals = SWEEPS[kind] if values is None else tuple(float(v) for v in values)
    if not vals:
        raise ValueError(f"sweep {kind}: no values")
    return [base.replace(**SWEEP_BASE[kind], **{kind: v}) for v in vals]


def _run_one(job: dict[str, Any]) -> ContinuumResult:
    res = run_continuum(
        job["config"],
        solver=job["solver"],
        closure=job["closure"],
        params=job["params"],
        t_end=job["t_end"],
        progress=False,
        **job["options"],
    )
    if job["out"] is not None:
        write_results(res, job["out"], force=job["force"], figures=job["figures"])
    return res


def run_sweep(
    kind: str,
    *,
    values: Sequence[float] | None = None,
    base: ContinuumConfig | None = None,
    solver: str = "advection-diffusion",
    closure: str = "rousseau",
    params: ContinuumParameters | None = None,
    t_end: float = 60000.0,
    out_dir: str | Path | None = None,
    force: bool = False,
    workers: int | None = None,
    run_figures: bool = False,
    figures: bool = True,
    progress: bool = True,
    **options: Any,
) -> tuple[list[ContinuumResult], pd.DataFrame]:
    """Run the sweep ``kind`` in parallel; write its files if ``out_dir`` is given.

    Parameters
    ----------
    kind : {"Ns", "r"}
    values : sequence of float, optional
        Default :data:`SWEEPS` [kind].
    base : ContinuumConfig, optional
        The other parameters (its rheology must be picklable when workers > 1: tables, or
        module-level functions).
    solver, closure, params, t_end, options
        As :func:`model.continuum.run_continuum`.
    out_dir : path, optional
        ``OUT/<kind>_<value>/`` per run, ``OUT/sweep_<kind>.csv``, ``OUT/figures/sweep_<kind>``.
    force : bool
        Overwrite existing outputs.
    workers : int, optional
        Processes (default: the CPU count, at most the number of runs; 1 runs in this process).
    run_figures : bool
        Also draw the four figures of every run.
    figures : bool
        Draw the combined figure (with ``out_dir``).
    progress : bool
        A tqdm bar over the runs.

    Returns
    -------
    results, table : list of ContinuumResult, DataFrame
    """
    configs = sweep_configs(kind, values, base)
    params = ContinuumParameters() if params is None else params
    out = RunDir(out_dir) if out_dir is not None else None
    names = [f"{kind}_{getattr(c, kind):g}" for c in configs]
    if out is not None:
        mine = [f"sweep_{kind}.csv"] + ([f"figures/sweep_{kind}.png"] if figures else [])
        mine += [f"{n}/{f}" for n in names for f in OUTPUT_FILES[: None if run_figures else 4]]
        out.check_writable(mine, force=force)
    jobs = [
        {
            "config": c,
            "solver": solver,
            "closure": closure,
            "params": params,
            "t_end": t_end,
            "options": options,
            "out": None if out is None else out.path / n,
            "force": force,
            "figures": run_figures,
        }
        for c, n in zip(configs, names, strict=True)
    ]
    n_workers = min(len(jobs), workers or os.cpu_count() or 1)
    if n_workers > 1:
        try:  # worker processes receive the jobs pickled
            pickle.dumps(jobs[0])
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ValueError(
                "the sweep's configuration cannot be sent to worker processes (a rheology given "
                "as a lambda or local function?): give tables or module-level functions, or "
                f"workers=1 ({exc})"
            ) from exc
    bar = tqdm(total=len(jobs), disable=not progress, desc=f"sweep {kind}", unit="run")
    if n_workers <= 1:
        results = []
        for job in jobs:
            results.append(_run_one(job))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=n_workers) as pool:
            futures = [pool.submit(_run_one, job) for job in jobs]
            for f in futures:
                f.add_done_callback(lambda _f: bar.update())
            results = [f.result() for f in futures]
    bar.close()
    rows = []
    for c, res in zip(configs, results, strict=True):
        s = res.summary
        rows.append(
            {
                kind: getattr(c, kind),
                "Ns": c.Ns,
                "r": c.r,
                "closure": closure,
                "solver": solver,
                "a1": s["a1"],
                "b": s["b"],
                "phi_max_final": s["phi_max_final"],
                "z_c_final": s["z_c_final"],
                "mass_error": s["mass_error"],
                "n_steps": s["n_steps"],
                "wall_s": s["wall_s"],
            }
        )
    table = pd.DataFrame(rows)
    if out is not None and figures:
        from model.continuum import plots  # lazy: matplotlib only when figures are drawn

        labels = [f"{kind} = {getattr(c, kind):g}" for c in configs]
        fixed = ", ".join(f"{k} = {v:g}" for k, v in SWEEP_BASE[kind].items())
        plots.plot_sweep(
            results, labels, out.figures_dir / f"sweep_{kind}", title=f"{closure}, {fixed}"
        )
    if out is not None:
        out.write_csv(f"sweep_{kind}.csv", table)
    return results, table
