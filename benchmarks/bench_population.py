"""The dilute population on the flume bed: consistency errors and the time of ``--from-run``.

Prints
- the consistency checks of the test suite, with their measured errors: with D = 0 the
  population's mean against the intruder model's terminal vertical velocity (largest error over
  the run, in % of the rise), with constant S_r and D the spread's growth against sqrt(2 D t), and
  the mass of each phase (advection-diffusion and multiphase);
- the wall time of ``population_from_runs`` (what ``python -m model continuum --from-run RUN``
  runs, figures included) and of the same without figures, each as a ratio to the bare
  advection-diffusion ``solve`` of the same population in the same process (the baseline), and
  the wall and CPU time of the whole command in a fresh interpreter (imports included).

    python benchmarks/bench_population.py [RUN]

RUN defaults to a synthetic run directory written in a temporary folder (the test suite's
exponential profile). The machine's 2 cores are shared: expect noise of tens of %.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout
sys.path.insert(0, str(ROOT / "tests"))

from test_population import write_run  # noqa: E402

from model.continuum.advection_diffusion import (  # noqa: E402
    closure_coefficients,
    constant_coefficients,
    solve,
)
from model.continuum.flume_bed import flume_bed  # noqa: E402
from model.continuum.setup import bed_fields, make_grid  # noqa: E402
from model.population import (  # noqa: E402
    PopulationStart,
    initial_population,
    intruder_curve,
    population_statistics,
    run_population,
)
from model.population.cli import default_width_mm, population_from_runs  # noqa: E402


def consistency(tmp: Path) -> None:
    run = write_run(tmp / "gentle", lam_mm=4.0)
    bed = flume_bed([run], bed_height_mm=6.0)
    for closure in ("rousseau", "guillard"):
        pred = intruder_curve(bed, 4.0, closure=closure, terminal=True)
        res = run_population(
            bed, PopulationStart((4.0,), width_mm=0.1), closure=closure, diffusion_factor=0.0,
            n_cells=150, t_end_s=0.8 * pred.duration_s, n_times=41,
        )  # fmt: skip
        st = res.statistics_table()
        z = np.interp(st["t_s"], pred.trajectory["t_s"], -pred.trajectory["depth_mm"])
        err = np.max(np.abs(st["elevation_mean_mm"] - z)) / 4.0
        print(
            f"D = 0, {closure}: population mean vs intruder terminal velocity: largest error "
            f"{100 * err:.3g} % of the 4 mm rise (test bound 1 %), up to {-z[-1]:.2g} mm below "
            "the bed line"
        )
    bed = flume_bed([write_run(tmp / "flat")], bed_height_mm=10.0)
    cfg = bed.config(n_cells=400)
    grid = make_grid(cfg)
    phi_l0 = initial_population(PopulationStart((7.0,), 0.3, 1e-3), bed, grid)
    times = np.linspace(0.0, 60.0, 7)
    sol = solve(
        1 - phi_l0, grid, constant_coefficients(-1e-3, 2e-4, grid.n - 1), times,
        reconstruction="muscl", rtol=1e-8, atol=1e-13,
    )  # fmt: skip
    _, _, std = population_statistics(grid.centres, grid.dz, 1 - sol.phi)
    rel = np.sqrt(std[1:] ** 2 - std[0] ** 2) / np.sqrt(2 * 2e-4 * times[1:]) - 1
    print(
        f"constant S_r, D: spread growth vs sqrt(2 D t): largest relative error "
        f"{100 * np.max(np.abs(rel)):.3g} % (test bound 1 %)"
    )
    run = write_run(tmp / "mass")
    bed = flume_bed([run])
    start = PopulationStart((4.0,), width_mm=0.3)
    for solver, kw in (
        ("advection-diffusion", {"t_end_s": 1.0}),
        ("multiphase", {"t_end_s": 0.05}),
    ):
        res = run_population(bed, start, solver=solver, n_times=5, **kw)
        errs = ", ".join(f"{k} {v:.2g}" for k, v in res.summary["mass_error_by_phase"].items())
        print(f"mass of each phase, {solver}: relative change {errs}")


def timing(run: Path, tmp: Path) -> None:
    bed = flume_bed([run])
    start = PopulationStart((bed.runs[0].initial_depth_mm,), default_width_mm(bed))
    res = run_population(bed, start)  # warm-up, and the grid and times of the baseline
    cfg = res.config
    grid = make_grid(cfg)
    coeffs = closure_coefficients(res.closure, cfg, res.params, bed_fields(cfg, grid))
    phi0 = 1 - initial_population(start, bed, grid)
    tic = time.perf_counter()
    solve(phi0, grid, coeffs, res.times_tilde, reconstruction="muscl", rtol=1e-7, atol=1e-12)
    base = time.perf_counter() - tic
    rows = []
    for figures in (False, True):
        tic = time.perf_counter()
        s = population_from_runs([run], tmp / f"out{figures}", figures=figures, progress=False)
        rows.append((figures, time.perf_counter() - tic, s["population"]["t_end_s"]))
    print(f"baseline: bare advection-diffusion solve of the same population: {base:.3g} s")
    for figures, wall, t_end in rows:
        print(
            f"population_from_runs ({'with' if figures else 'without'} figures, t_end "
            f"{t_end:.3g} s): {wall:.3g} s = {wall / base:.3g} x the baseline"
        )
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    tic = time.perf_counter()
    cmd = [sys.executable, "-m", "model", "continuum", "--from-run", str(run), "--out",
           str(tmp / "cli"), "--no-progress"]  # fmt: skip
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    wall = time.perf_counter() - tic
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(
        f"python -m model continuum --from-run (fresh interpreter, imports and figures): wall "
        f"{wall:.3g} s, CPU {cpu:.3g} s (target < 5 s)"
    )


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        run = Path(sys.argv[1]) if len(sys.argv) > 1 else write_run(tmp / "synthetic")
        consistency(tmp)
        timing(run, tmp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
