"""Speed of one model prediction on a measured profile (target: < 20 ms median).

Prints the median wall time of `model.predict` (rousseau, beta = 0.9, start 6 mm deep, measured
profile of 41 rows with extrapolation below) and of guillard, and their ratio to two baselines
measured in the same process: one scipy solve_ivp (RK45) on the trivial linear ODE y' = -y over
[0, 10], and one vectorised evaluation of the profile's fields on 1000 depths.

    python benchmarks/bench_model.py [--repeat N]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from flume.material import Material
from model import IntruderFields, MeasuredProfile, Start, predict

MATERIAL = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)


def median_time(fn, repeat: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        tic = time.perf_counter()
        fn()
        times.append(time.perf_counter() - tic)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    logging.getLogger("model").setLevel(logging.ERROR)  # the extrapolation warning, 2000 times
    rng = np.random.default_rng(0)
    depth = np.linspace(-1e-3, 5e-3, 41)
    u = 0.05 * np.exp(-np.clip(depth, 0, None) / 1.5e-3) * np.exp(0.01 * rng.standard_normal(41))
    u = np.sort(u)[::-1]
    prof = MeasuredProfile.from_arrays(depth, u)

    base_ode = median_time(lambda: solve_ivp(lambda t, y: -y, (0, 10), [1.0]), args.repeat)
    fields = IntruderFields(prof, MATERIAL)
    zs = -np.linspace(0.01, 1.2, 1000)
    base_fields = median_time(lambda: fields(zs), args.repeat)
    print(f"baseline solve_ivp(RK45, y'=-y): {base_ode * 1e3:.3f} ms")
    print(f"baseline fields on 1000 depths:  {base_fields * 1e3:.3f} ms")
    for closure, beta in (("rousseau", 0.9), ("rousseau", 0.0), ("guillard", 0.0)):

        def run(closure=closure, beta=beta):
            return predict(prof, MATERIAL, Start(6e-3), closure=closure, beta=beta)

        t = median_time(run, args.repeat)
        p = run()
        print(
            f"predict {closure:8s} beta={beta:3.1f}: median {t * 1e3:6.2f} ms "
            f"(x{t / base_ode:5.1f} solve_ivp baseline, x{t / base_fields:5.1f} fields baseline) "
            f"[{p.solver['method_used']}, nfev {p.solver.get('full', {}).get('nfev', 0)}, "
            f"slope {p.slope:.4f}, {p.duration_s:.2f} s, extrapolated={p.extrapolated}] "
            f"{'OK' if t < 0.020 else 'SLOWER THAN 20 ms'}"
        )
    n = 64
    tic = time.perf_counter()
    for i in range(n):
        predict(prof, MATERIAL, Start((4 + 4 * i / n) * 1e-3), beta=0.9)
    print(f"64-repetition campaign (starts 4-8 mm): {time.perf_counter() - tic:.2f} s")


if __name__ == "__main__":
    main()
