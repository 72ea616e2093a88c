"""Benchmark: the trajectory statistics with default settings on recordings of 2 s to 600 s.

One configuration (preset ``Sh2W2r2.5``: d_s = 2 mm, d_l = 5 mm, 260 frames/s, start 2 d_s below
the bed line, tan(alpha) = 0.34) played at four speeds, so that the same z(x) path fills recordings
of 2, 4, 60 and 600 s: the plateau lasts 35 % of the recording and the rise 45 %, after which
the intruder moves along the bed line. For a duration D the grain velocity at the bed line is
``u_b = lambda (exp(z_0 / lambda) - 1) / (tan_alpha * 0.45 D)`` (the synthetic rise is analytic,
see ``data_synthetic.scene``), so a shorter recording is a faster one, as in the issue's 2-4 s
recordings. Trajectories come straight from the synthetic truth generator
(``data_synthetic.Scene.truth_intruder``, frame by frame, nothing rendered: 600 s are 156,000
frames; the tests use the 2 s and 4 s cases), restricted to the frames where the intruder is more than half inside the field of view,
with Gaussian tracking noise of ``--noise-px`` (default 0.1 px, five times what the tracker
reaches on rendered synthetic frames) on x and z.

Printed per duration (median over ``--seeds``, worst in brackets): the display step chosen,
the tan(alpha) error (%), the plateau-end error and the t_end error against the last frame before
the true line crossing, both in display steps, and the time of :func:`flume.statistics.analysis.analyse_trajectory`
with the scaled defaults against the same call with the thesis' fixed values (0.5 s step, 2 s,
60 s, lags 0.5-50 s, bed tolerance 0.05 d_s; ratio, same process). The issue's
criteria: |tan(alpha) error| < 3 %, plateau end and t_end within 2 display steps.

``--render DIR`` also renders the 2 s and 4 s recordings (520 and 1,040 frames of 1024 x 500 px)
and runs ``flume process`` on them with default settings (a few minutes).

Run: ``python benchmarks/bench_stats.py [--durations 2 4 60 600] [--seeds 0 1 2] [--noise-px 0.1]
[--preset Sh2W2r2.5] [--render DIR]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from data_synthetic.trajectory_cases import PRESET, scene_params, synthetic_case


def rendered_case(duration_s: float, out: Path, seed: int = 0, preset_name: str = PRESET) -> dict:
    """Render the same recording, run ``flume process`` on it with default settings, score it."""
    import data_synthetic as ds
    from flume import pipeline

    p = scene_params(duration_s, seed, preset_name)
    toml = ds.write_recording(p, out / "recording", fmt="png", progress=False, force=True)
    summary = pipeline.process(toml, out / "run", force=True, progress=False)
    truth = synthetic_case(duration_s, seed, 0.0, preset_name)[3]
    return score(summary, truth) | {"stage_errors": summary.get("stage_errors")}


def score(summary: dict, truth: dict) -> dict:
    """Errors of one analysis against the truth (tan in %, times in display steps)."""
    step = summary["position_step_s"]

    def steps(key, true):
        v = summary.get(key)
        return math.nan if v is None else (v - true) / step

    tan = summary.get("tan_alpha")
    return {
        "step_s": step,
        "tan_err_pct": math.nan if tan is None else 100.0 * (tan / truth["tan_alpha"] - 1.0),
        "plateau_err_steps": steps("plateau_end_s", truth["plateau_end_s"]),
        "t_end_err_steps": steps("t_end_s", truth["t_line_s"]),
        "n_warnings": len(summary.get("stats_warnings", [])),
    }


def main(argv: list[str] | None = None) -> int:
    from flume.statistics import analysis as stats

    # the warnings are counted, not shown
    logging.getLogger("flume.statistics.analysis").setLevel(logging.ERROR)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[2.0, 4.0, 60.0, 600.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--noise-px", type=float, default=0.1)
    ap.add_argument("--preset", default=PRESET, help=f"data_synthetic preset (default {PRESET})")
    ap.add_argument(
        "--render",
        type=Path,
        metavar="DIR",
        help="also render the 2 s and 4 s recordings into DIR and run `flume process` on them "
        "(minutes)",
    )
    args = ap.parse_args(argv)

    rows = []
    for dur in args.durations:
        for seed in args.seeds:
            obs, lines, exp, truth = synthetic_case(dur, seed, args.noise_px, args.preset)
            thesis = dataclasses.replace(
                exp,
                processing=dataclasses.replace(
                    exp.processing,
                    stats=dataclasses.replace(
                        exp.processing.stats,
                        position_step_s=0.5,
                        initial_window_s=2.0,
                        approach_window_s=60.0,
                        bed_reach_tol_ds=0.05,
                        msd_tau_edges_s=[0.5, 5.0, 50.0],
                    ),
                ),
            )
            band = {"inertial_band": {}}
            stats.analyse_trajectory(obs, lines, band, thesis)  # warm-up
            t0 = time.perf_counter()
            stats.analyse_trajectory(obs, lines, band, thesis)
            t_base = time.perf_counter() - t0
            t0 = time.perf_counter()
            an = stats.analyse_trajectory(obs, lines, band, exp)
            t_full = time.perf_counter() - t0
            rows.append(
                {"duration_s": dur, "seed": seed, **score(an.summary, truth)}
                | {"time_ratio": t_full / max(t_base, 1e-9), "frames": len(obs)}
            )
    df = pd.DataFrame(rows)
    ok = True
    print(
        f"{args.preset}, noise {args.noise_px} px, seeds {args.seeds}; median [worst |.|] over the seeds; "
        "time: scaled defaults / thesis' fixed values"
    )
    print(
        f"{'D (s)':>6} {'frames':>7} {'step (s)':>9} {'tan err %':>16} {'plateau (steps)':>18} "
        f"{'t_end (steps)':>18} {'time ratio':>10}"
    )
    for dur, g in df.groupby("duration_s"):

        def cell(col, g=g):
            v = g[col].to_numpy(float)
            worst = v[np.nanargmax(np.abs(v))] if np.isfinite(v).any() else math.nan
            return f"{np.nanmedian(v):+7.3f} [{worst:+6.2f}]"

        print(
            f"{dur:6g} {int(g['frames'].iloc[0]):7d} {g['step_s'].median():9.4g} "
            f"{cell('tan_err_pct'):>16} {cell('plateau_err_steps'):>18} "
            f"{cell('t_end_err_steps'):>18} {g['time_ratio'].median():10.1f}"
        )
        ok &= bool(
            (g["tan_err_pct"].abs() < 3).all()
            and (g["plateau_err_steps"].abs() <= 2).all()
            and (g["t_end_err_steps"].abs() <= 2).all()
        )
    if args.render:
        for dur in (2.0, 4.0):
            r = rendered_case(dur, args.render / f"D{dur:g}", args.seeds[0], args.preset)
            print(
                f"rendered {dur:g} s, flume process: step {r['step_s']:.4g} s, tan "
                f"{r['tan_err_pct']:+.3f} %, plateau {r['plateau_err_steps']:+.3f} steps, t_end "
                f"{r['t_end_err_steps']:+.3f} steps, stage errors {r['stage_errors'] or 'none'}"
            )
            ok &= abs(r["tan_err_pct"]) < 3 and abs(r["plateau_err_steps"]) <= 2
            ok &= abs(r["t_end_err_steps"]) <= 2
    print("criteria (tan < 3 %, plateau and t_end within 2 steps):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
