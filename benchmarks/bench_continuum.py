"""Speed and grid convergence of the advection-diffusion model II.71.

Targets: one run to t~ = 60000 at 80 cells in < 2 s; the N_s and the r sweeps together in < 30 s
on 2 cores (files and combined figures included). Prints, for every closure, the wall time of the
implicit (default) scheme and its ratio to the explicit forward-Euler scheme run in the same
process (the baseline), the sweeps' wall time with 2 workers and its ratio to 1 worker, and the
grid convergence of a1, max phi and z_c (40-640 cells, first-order and MUSCL face states).

    python benchmarks/bench_continuum.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from model.closures import CONTINUUM_CLOSURES
from model.continuum import ContinuumConfig
from model.continuum.advection_diffusion import run_advection_diffusion
from model.continuum.sweep import run_sweep


def timed(fn, repeat: int = 1):
    out, times = None, []
    for _ in range(repeat):
        tic = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - tic)
    return out, statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="skip the explicit baselines of the "
                    "slow closures and the grid study")  # fmt: skip
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    ok = True
    cfg = ContinuumConfig()
    print("one run, N_s = 1.5, r = 1.5, t~ = 60000, 80 cells (target < 2 s)")
    print(f"{'closure':<10} {'implicit s':>10} {'steps':>6} {'explicit s':>10} {'steps':>7} "
          f"{'ratio':>6} {'max|dphi|':>9} {'mass err':>9}")  # fmt: skip
    for closure in CONTINUUM_CLOSURES:
        imp, t_imp = timed(lambda c=closure: run_advection_diffusion(cfg, closure=c), args.repeat)
        ok &= t_imp < 2.0
        if args.quick and closure in ("constant", "guillard", "chassagne"):
            ex_txt = f"{'-':>10} {'-':>7} {'-':>6} {'-':>9}"
        else:
            ex, t_ex = timed(
                lambda c=closure: run_advection_diffusion(cfg, closure=c, time_scheme="explicit")
            )
            diff = abs(ex.phi - imp.phi).max()
            ex_txt = (f"{t_ex:>10.3f} {ex.summary['n_steps']:>7d} {t_ex / t_imp:>6.1f} "
                      f"{diff:>9.1e}")  # fmt: skip
        print(f"{closure:<10} {t_imp:>10.3f} {imp.summary['n_steps']:>6d} {ex_txt} "
              f"{imp.summary['mass_error']:>9.1e}")  # fmt: skip

    print("\nboth sweeps (N_s: 0.5-2 at r = 1.5; r: 1.25-2.25 at N_s = 1), rousseau, with files "
          "and combined figures (target < 30 s on 2 cores)")  # fmt: skip
    walls = {}
    for workers in (2, 1):
        with tempfile.TemporaryDirectory() as tmp:
            tic = time.perf_counter()
            for kind in ("Ns", "r"):
                run_sweep(kind, out_dir=tmp, workers=workers, progress=False)
            walls[workers] = time.perf_counter() - tic
        print(f"  {workers} worker(s): {walls[workers]:.2f} s")
    ok &= walls[2] < 30.0
    print(f"  ratio 2 workers / 1 worker: {walls[2] / walls[1]:.2f}")

    if not args.quick:
        print("\ngrid convergence, N_s = 1.5, r = 1.5, t~ = 60000")
        print(f"{'closure':<10} {'faces':<11} {'cells':>5} {'a1':>7} {'max phi':>8} {'z_c':>7} "
              f"{'s':>6}")  # fmt: skip
        for closure in ("constant", "rousseau", "chassagne"):
            for rec, cells in (("first-order", (40, 80, 160, 320, 640)), ("muscl", (40, 80, 320))):
                for n in cells:
                    r, t = timed(
                        lambda c=closure, n=n, rec=rec: run_advection_diffusion(
                            cfg.replace(n_cells=n), closure=c, reconstruction=rec
                        )
                    )
                    s = r.summary
                    print(f"{closure:<10} {rec:<11} {n:>5d} {s['a1']:>7.4f} "
                          f"{s['phi_max_final']:>8.4f} {s['z_c_final']:>7.4f} {t:>6.2f}")  # fmt: skip
    print("\nall targets met" if ok else "\nTARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
