"""The three-phase PISO model against the advection-diffusion model, and its speed.

For each force closure (constant, rousseau, guillard) at N_s = 1.5, r = 1.5, 80 cells, t~ = 60000:
one multi-phase run (with a tqdm bar) and one advection-diffusion run in the same process, then

- the speed: wall time of each and their ratio (the thesis reports 1000x, III.3; target: the
  multi-phase run under 5 min on 2 cores);
- the consistency (III.3): max |z_c^MP - z_c^AD| over the stored times t~ >= 1000 (target
  0.2 d_l), the L1 difference of the final profiles over the layer's mass (target <= 10 %), a1 of
  both next to the thesis' 0.49 (multi-phase) and 0.68 (DEM), max phi^s at the end; against the
  advection-diffusion default (80 cells, first-order Godunov) and against a converged reference
  (MUSCL, 320 cells), for the multi-phase fluxes with MUSCL (default) and first-order face values;
- the II.3 assumptions measured on the multi-phase solution (after t~ = 1000 and over the whole
  run): |Phi^s w^m| / |Phi^s (w^s - w^m)|, |Phi^s Dw^s/Dt| / |granular drag|,
  |fluid drag| / |granular drag|, max |Phi(t) - Phi(0)|;
- the mass error of each phase;

plus the rest state (max |w| after t~ = 1000, p^m against II.41), the time-step limit of the
appendix's explicit order (bisection) against the compaction-wave estimate dz~/c, and, with
``--refine``, the same comparison at 160 cells (the difference is first order in dz~: numerical
diffusion).

    python benchmarks/bench_multiphase.py [--closures constant rousseau guillard] [--refine]
        [--reconstructions muscl first-order] [--t-end 60000] [--json OUT.json] [--no-progress]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from model.closures import ContinuumParameters
from model.continuum.advection_diffusion import run_advection_diffusion
from model.continuum.multiphase import (
    MultiphaseSettings,
    UnstableRunError,
    compaction_wave_speed,
    initial_state,
    integrate,
    make_problem,
    run_multiphase,
)
from model.continuum.setup import ContinuumConfig, make_grid

THESIS_A1_MULTIPHASE = 0.49
THESIS_A1_DEM = 0.68


def _l1(mp, ad, mass: float) -> float:
    """L1 difference of the final phi^s profiles over the layer's mass, on the coarser grid."""
    k = ad.phi.shape[1] // mp.phi.shape[1]
    ref = ad.phi[-1].reshape(mp.phi.shape[1], k).mean(axis=1)
    return float(np.abs(mp.phi[-1] - ref).sum() * mp.dz_tilde / mass)


def compare(
    closure: str, n_cells: int, t_end: float, progress: bool, reconstruction: str, reference
) -> dict:
    """One multi-phase run against the advection-diffusion default (same grid, first-order
    Godunov) and against a converged advection-diffusion reference (MUSCL, 4x the cells)."""
    cfg = ContinuumConfig(n_cells=n_cells)
    tic = time.perf_counter()
    ad = run_advection_diffusion(cfg, closure=closure, t_end=t_end)
    t_ad = time.perf_counter() - tic
    tic = time.perf_counter()
    mp = run_multiphase(
        cfg, closure=closure, t_end=t_end, progress=progress, reconstruction=reconstruction
    )
    t_mp = time.perf_counter() - tic
    late = mp.times_tilde >= 1000.0
    dzc = np.abs(mp.z_c_tilde - ad.z_c_tilde)
    dzc_ref = np.abs(mp.z_c_tilde - reference.z_c_tilde)
    s = mp.summary
    return {
        "closure": closure,
        "n_cells": n_cells,
        "reconstruction": reconstruction,
        "wall_multiphase_s": t_mp,
        "wall_advection_diffusion_s": t_ad,
        "speed_ratio": t_mp / t_ad,
        "n_steps_multiphase": s["n_steps"],
        "n_steps_advection_diffusion": ad.summary["n_steps"],
        "dz_c_max_after_1000": float(dzc[late].max()),
        "dz_c_max_whole_run": float(dzc.max()),
        "L1_final_over_mass": _l1(mp, ad, cfg.layer_mass),
        "dz_c_max_after_1000_vs_reference": float(dzc_ref[late].max()),
        "L1_final_over_mass_vs_reference": _l1(mp, reference, cfg.layer_mass),
        "a1_multiphase": s["a1"],
        "a1_advection_diffusion": ad.summary["a1"],
        "a1_reference": reference.summary["a1"],
        "phi_max_multiphase": s["phi_max_final"],
        "phi_max_advection_diffusion": ad.summary["phi_max_final"],
        "phi_max_reference": reference.summary["phi_max_final"],
        "z_c_final_multiphase": s["z_c_final"],
        "z_c_final_advection_diffusion": ad.summary["z_c_final"],
        "mass_error_by_phase": s["mass_error_by_phase"],
        "mass_error_phi_s_share": s["mass_error_phi_s_share"],
        "assumptions_after_1000": s["assumptions_II3_after_fit_t_min"],
        "assumptions_whole_run": s["assumptions_II3_whole_run"],
        "courant_mixture_fluid": mp.solver_info["courant_mixture_fluid"],
        "dt_range": [mp.solver_info["dt_min"], mp.solver_info["dt_max"]],
    }


def rest_state() -> dict:
    cfg = ContinuumConfig()
    grid = make_grid(cfg)
    pb = make_problem(
        cfg, "constant", ContinuumParameters(F_l_constant=0.0), MultiphaseSettings(), grid
    )
    s0 = initial_state(pb, np.zeros(grid.n))
    s = integrate(pb, s0, np.array([0.0, 1000.0])).states[-1]
    w = s.Phi * pb.Gb * pb.dz
    weight = np.cumsum(w[::-1])[::-1] - 0.5 * w
    p41 = cfg.normal_pressure_gradient * (cfg.h_tilde - grid.centres)
    dev = np.abs(s.p_m / p41 - 1)
    return {
        "max_velocity_after_1000": float(max(np.abs(a).max() for a in (s.w_m, s.w_f, s.w_s))),
        "p_m_vs_weight_of_grains_above": float(np.abs(s.p_m / weight - 1).max()),
        "p_m_vs_II41_Phi_0.61_max": float(dev.max()),
        "p_m_vs_II41_Phi_0.61_below_z6.5": float(dev[grid.centres < 6.5].max()),
        "Phi_range": [float(s.Phi.min()), float(s.Phi.max())],
    }


def appendix_order_limit(n_cells: int = 80) -> dict:
    """Largest stable dt~ of the appendix's order (p^m explicit), by bisection on a perturbed bed."""
    cfg = ContinuumConfig(n_cells=n_cells)
    grid = make_grid(cfg)

    def stable(dt: float) -> bool:
        st = MultiphaseSettings(dt_tilde=dt, mixture_pressure="explicit", check_limits=False)
        pb = make_problem(cfg, "constant", ContinuumParameters(F_l_constant=0.0), st, grid)
        s0 = initial_state(pb, np.zeros(grid.n))
        s0.Phi = s0.Phi + 2e-5 * np.sin(2 * np.pi * grid.centres / cfg.h_tilde)
        s0.p_m = pb.jj(s0.Phi)[0]
        try:
            with np.errstate(
                all="ignore"
            ):  # the unstable runs overflow before the guard stops them
                s = integrate(pb, s0, np.array([0.0, 400 * dt])).states[-1]
        except UnstableRunError:
            return False
        return bool(np.abs(s.w_m).max() < 1e-3)

    lo, hi = 1e-4, 0.05
    for _ in range(12):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    pb = make_problem(cfg, "constant", ContinuumParameters(), MultiphaseSettings(), grid)
    c = float(compaction_wave_speed(pb, initial_state(pb).Phi).max())
    steps = 60000.0 / lo
    return {
        "n_cells": n_cells,
        "dt_stable_max": lo,
        "dz_over_c": grid.dz / c,
        "c_max": c,
        "steps_to_60000": steps,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--closures", nargs="+", default=["constant", "rousseau", "guillard"])
    ap.add_argument("--t-end", type=float, default=60000.0)
    ap.add_argument("--refine", action="store_true", help="also at 160 cells")
    ap.add_argument(
        "--reconstructions",
        nargs="+",
        default=["muscl", "first-order"],
        help="face values of the multi-phase upwind fluxes to compare",
    )
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args()

    out: dict = {"rest_state": rest_state()}
    print("rest state:", json.dumps(out["rest_state"]))
    out["appendix_order"] = appendix_order_limit()
    print("appendix order (explicit p^m):", json.dumps(out["appendix_order"]))
    rows = []
    for closure in args.closures:
        reference = run_advection_diffusion(
            ContinuumConfig(n_cells=320), closure=closure, t_end=args.t_end, reconstruction="muscl"
        )
        for n in (80, 160) if args.refine else (80,):
            for rec in args.reconstructions:
                r = compare(closure, n, args.t_end, not args.no_progress, rec, reference)
                rows.append(r)
                print(json.dumps(r))
    out["comparisons"] = rows

    print()
    print(
        "| closure | cells | MP faces | MP wall [s] | AD wall [s] | ratio | max dz_c AD / ref | "
        "L1 AD / ref | a1 MP | a1 AD / ref | max phi MP | max phi AD / ref |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['closure']} | {r['n_cells']} | {r['reconstruction']} | "
            f"{r['wall_multiphase_s']:.1f} | {r['wall_advection_diffusion_s']:.2f} | "
            f"{r['speed_ratio']:.0f} | {r['dz_c_max_after_1000']:.3f} / "
            f"{r['dz_c_max_after_1000_vs_reference']:.3f} | "
            f"{100 * r['L1_final_over_mass']:.1f} / "
            f"{100 * r['L1_final_over_mass_vs_reference']:.1f} % | {r['a1_multiphase']:.3f} | "
            f"{r['a1_advection_diffusion']:.3f} / {r['a1_reference']:.3f} | "
            f"{r['phi_max_multiphase']:.3f} | {r['phi_max_advection_diffusion']:.3f} / "
            f"{r['phi_max_reference']:.3f} |"
        )
    print(f"(thesis: a1 = {THESIS_A1_MULTIPHASE} multi-phase, {THESIS_A1_DEM} DEM; speed-up 1000x)")
    print()
    print("| closure | cells | MP faces | w^m share | acceleration / drag | fluid drag / drag | "
          "max dPhi | mass error (max phase) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        a = r["assumptions_after_1000"]
        print(
            f"| {r['closure']} | {r['n_cells']} | {r['reconstruction']} | {a['w_m_ratio']:.1e} | "
            f"{a['inertia_ratio']:.1e} "
            f"| {a['fluid_drag_ratio']:.1e} | {a['Phi_change']:.1e} | "
            f"{max(r['mass_error_by_phase'].values()):.1e} |"
        )
    worst = max(r["wall_multiphase_s"] for r in rows if r["n_cells"] == 80)
    print(f"\nslowest multi-phase run at 80 cells: {worst:.1f} s (target < 300 s)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
