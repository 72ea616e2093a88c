"""Command line of the continuum models: ``python -m model continuum|continuum-sweep``.

``add_cli(subparsers)`` registers both sub-commands on ``model.cli``'s parser::

    python -m model continuum --solver advection-diffusion --closure rousseau --Ns 1.5 --r 1.5 \\
        --t-end 60000 --out DIR [--cells 80] [--set NAME=VALUE ...] [--rheology FILE.csv] [--force]
    python -m model continuum-sweep --sweep both --out DIR [--workers 2] [--force]

``--set`` overrides any field of :class:`model.continuum.setup.ContinuumConfig` (slope, h_tilde,
z0_tilde, g, layer_tolerance, ...), of its material (d_l_m, rho_p, rho_f, phi_max; r for d_s) or of
:class:`model.closures.ContinuumParameters` (mu_c, F_l_constant, S_r0, C_0, D_0, ...).
``--rheology`` reads a CSV with columns ``z_tilde, gdot_tilde, tau_tilde`` (dimensionless,
optional ``p_tilde``) or ``z_m, gdot_1_s, tau_Pa`` (SI, z above the bottom of the bed).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

import pandas as pd

from flume.material import Material
from flume.rundir import RunDir
from model.closures import CONTINUUM_CLOSURES, ContinuumParameters
from model.continuum.advection_diffusion import RECONSTRUCTIONS, TIME_SCHEMES
from model.continuum.multiphase import multiphase_options
from model.continuum.outputs import OUTPUT_FILES, write_results
from model.continuum.setup import ContinuumConfig, Rheology
from model.continuum.solvers import SOLVERS, run_continuum
from model.continuum.sweep import SWEEPS, run_sweep

__all__ = ["add_cli", "config_from_args", "read_rheology_csv"]

#: what --set may change of the configuration: its plain fields, the material's and the size ratio
_CONFIG_FIELDS = {
    **{
        f.name: f
        for f in dataclasses.fields(ContinuumConfig)
        if f.name not in ("rheology", "material")
    },
    **{f.name: f for f in dataclasses.fields(Material) if f.name != "d_s_m"},
    "r": dataclasses.field(default=1.5),
}
_PARAM_FIELDS = {f.name: f for f in dataclasses.fields(ContinuumParameters)}


def read_rheology_csv(path: str | Path, config: ContinuumConfig) -> Rheology:
    """A :class:`Rheology` from a CSV file (dimensionless or SI columns, see the module doc)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--rheology {path}: no such file")
    df = pd.read_csv(path)
    cols = set(df.columns)
    if {"z_tilde", "gdot_tilde", "tau_tilde"} <= cols:
        z = df["z_tilde"].to_numpy(float)
        p = (z, df["p_tilde"].to_numpy(float)) if "p_tilde" in cols else None
        try:
            return Rheology(
                gdot=(z, df["gdot_tilde"].to_numpy(float)),
                tau=(z, df["tau_tilde"].to_numpy(float)),
                p=p,
            )
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
    if {"z_m", "gdot_1_s", "tau_Pa"} <= cols:
        try:
            return Rheology.from_si(
                df["z_m"], df["gdot_1_s"], df["tau_Pa"],
                d_l_m=config.material.d_l_m, rho_p=config.material.rho_p, g=config.g,
            )  # fmt: skip
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
    raise ValueError(
        f"{path}: expected columns z_tilde, gdot_tilde, tau_tilde [, p_tilde] or z_m, gdot_1_s, "
        f"tau_Pa; found {', '.join(df.columns)}"
    )


def _convert(name: str, field: dataclasses.Field, text: str) -> Any:
    if text.lower() == "none" and field.default is None:
        return None
    try:
        return int(text) if isinstance(field.default, int) else float(text)
    except ValueError as exc:
        raise ValueError(f"--set {name}={text}: expected a number") from exc


def _overrides(pairs: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    cfg, par = {}, {}
    for item in pairs or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        if name in _CONFIG_FIELDS:
            cfg[name] = _convert(name, _CONFIG_FIELDS[name], value.strip())
        elif name in _PARAM_FIELDS:
            par[name] = _convert(name, _PARAM_FIELDS[name], value.strip())
        else:
            known = ", ".join([*_CONFIG_FIELDS, *_PARAM_FIELDS])
            raise ValueError(f"--set {name}: unknown parameter; known: {known}")
    return cfg, par


def config_from_args(args: argparse.Namespace) -> tuple[ContinuumConfig, ContinuumParameters]:
    """ContinuumConfig and ContinuumParameters from the parsed options (validated)."""
    cfg_kw, par_kw = _overrides(args.set)
    for opt, name in (("Ns", "Ns"), ("r", "r"), ("cells", "n_cells")):
        v = getattr(args, opt, None)
        if v is not None:
            cfg_kw[name] = v
    for opt, name in (("F_l", "F_l_constant"), ("mu_c", "mu_c"), ("Sr0", "S_r0"), ("D0", "D_0")):
        v = getattr(args, opt, None)
        if v is not None:
            par_kw[name] = v
    config = ContinuumConfig().replace(**cfg_kw)
    if args.rheology:
        config = config.replace(rheology=read_rheology_csv(args.rheology, config))
    return config, ContinuumParameters(**par_kw)


def _common(p: argparse.ArgumentParser, sweep: bool) -> None:
    d = ContinuumConfig()
    p.add_argument("--solver", choices=SOLVERS, default="advection-diffusion",
                   help="advection-diffusion (II.71) or multiphase (II.58-II.63) "
                   "[default: advection-diffusion]")  # fmt: skip
    p.add_argument("--closure", choices=CONTINUUM_CLOSURES, default="rousseau",
                   help="guillard (F_l(mu), c = 3), constant (F_l = 1, c = 3), rousseau (c(phi), "
                   "F_l = F_0 f(r) c p~), chassagne (S_r0 I^0.85, D_0 I^0.85) [default: rousseau]")  # fmt: skip
    if not sweep:
        p.add_argument(
            "--Ns", type=float, default=None, help=f"small-grain layers [default {d.Ns}]"
        )
        p.add_argument("--r", type=float, default=None, help=f"size ratio d_l/d_s [default {d.r}]")
    p.add_argument("--t-end", type=float, default=60000.0,
                   help="final time t~ = t sqrt(g/d_l) [default 60000]")  # fmt: skip
    p.add_argument("--cells", type=int, default=None,
                   help=f"number of cells over h~ [default {d.n_cells}: dz~ = h~/80]")  # fmt: skip
    p.add_argument("--time-scheme", choices=TIME_SCHEMES, default="implicit",
                   help="advection-diffusion: implicit BDF or explicit forward Euler under the "
                   "CFL and diffusion limits [default: implicit]")  # fmt: skip
    p.add_argument("--reconstruction", choices=RECONSTRUCTIONS, default="first-order",
                   help="advection-diffusion: Godunov on the cell averages (first order, the "
                   "thesis') or MUSCL minmod (second order) [default: first-order]")  # fmt: skip
    p.add_argument("--rtol", type=float, default=1e-6, help="implicit scheme: rtol [1e-6]")
    p.add_argument("--atol", type=float, default=1e-10, help="implicit scheme: atol [1e-10]")
    p.add_argument("--F-l", type=float, default=None, dest="F_l",
                   help="constant closure: F_l [default 1]")  # fmt: skip
    p.add_argument("--mu-c", type=float, default=None, dest="mu_c",
                   help="guillard: mu_c [default: the bed's minimum of mu, 0.2499]")  # fmt: skip
    p.add_argument("--Sr0", type=float, default=None, help="rousseau/chassagne: S_r0 [0.049]")
    p.add_argument("--D0", type=float, default=None, help="chassagne: D_0 [0.01]")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override any ContinuumConfig or ContinuumParameters field (repeatable)")  # fmt: skip
    p.add_argument("--mp-set", action="append", default=[], metavar="NAME=VALUE",
                   help="multiphase: override a MultiphaseSettings field, e.g. dt_tilde=0.5, cfl, "
                   "dt_max, reconstruction, mixture_pressure, eta_f_Pa_s (repeatable)")  # fmt: skip
    p.add_argument("--rheology", metavar="FILE.csv", default=None,
                   help="own rheology profiles: z_tilde, gdot_tilde, tau_tilde [, p_tilde] or "
                   "z_m, gdot_1_s, tau_Pa [default: DEM fits III.1]")  # fmt: skip
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true",
                   help="write the CSVs and summary.json only (figures cost more than the solve)")  # fmt: skip


def _options(args: argparse.Namespace) -> dict[str, Any]:
    if args.solver == "multiphase":
        return multiphase_options(args.mp_set)
    return {  # advection-diffusion (argparse allows only SOLVERS)
        "time_scheme": args.time_scheme,
        "reconstruction": args.reconstruction,
        "rtol": args.rtol,
        "atol": args.atol,
    }


def _continuum_command(args: argparse.Namespace) -> int:
    config, params = config_from_args(args)
    # refuse before computing: a long run should not end on an existing folder
    RunDir(args.out).check_writable(OUTPUT_FILES[: 4 if args.no_figures else None], args.force)
    tic = time.perf_counter()
    res = run_continuum(
        config,
        solver=args.solver,
        closure=args.closure,
        params=params,
        t_end=args.t_end,
        progress=not args.no_progress,
        **_options(args),
    )
    path = write_results(res, args.out, force=args.force, figures=not args.no_figures)
    s = res.summary
    a1 = "n/a" if s["a1"] is None else f"{s['a1']:.4g}"
    print(
        f"{args.solver}, {args.closure}, Ns = {config.Ns:g}, r = {config.r:g}: a1 = {a1}, "
        f"max phi_s(t~ = {s['t_end']:g}) = {s['phi_max_final']:.4g}, z_c = {s['z_c_final']:.4g}, "
        f"mass error {s['mass_error']:.2g}, {s['n_steps']} steps, solve {s['wall_s']:.3g} s "
        f"(total {time.perf_counter() - tic:.3g} s)"
    )
    print(f"wrote {path}")
    return 0


def _sweep_command(args: argparse.Namespace) -> int:
    config, params = config_from_args(args)
    kinds = ("Ns", "r") if args.sweep == "both" else (args.sweep,)
    for kind in kinds:
        values = args.Ns_values if kind == "Ns" else args.r_values
        tic = time.perf_counter()
        _, table = run_sweep(
            kind,
            values=values,
            base=config,
            solver=args.solver,
            closure=args.closure,
            params=params,
            t_end=args.t_end,
            out_dir=args.out,
            force=args.force,
            workers=args.workers,
            run_figures=args.run_figures,
            figures=not args.no_figures,
            progress=not args.no_progress,
            **_options(args),
        )
        print(f"sweep {kind} ({time.perf_counter() - tic:.3g} s):")
        print(table[[kind, "a1", "b", "phi_max_final", "z_c_final", "mass_error"]].to_string(
            index=False, float_format=lambda v: f"{v:.4g}"))  # fmt: skip
    print(f"wrote {Path(args.out).resolve()}")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    """Register ``continuum`` and ``continuum-sweep`` on ``subparsers``."""
    p = subparsers.add_parser(
        "continuum",
        help="continuum segregation of a small-grain layer (advection-diffusion II.71 or "
        "multi-phase), thesis chapter III",
        description="Runs one continuum model in the DEM configuration of thesis III.1 (or your "
        "overrides) and writes center_of_mass.csv, profiles.csv, coefficients.csv, summary.json "
        "and figures/continuum_{map,zc,profiles,coefficients} into --out. Dimensionless with "
        "d_l and sqrt(g d_l).",
    )
    _common(p, sweep=False)
    p.set_defaults(func=_continuum_command)
    s = subparsers.add_parser(
        "continuum-sweep",
        help="the N_s sweep (0.5-2, III.7) and the r sweep (1.25-2.25 at N_s = 1, III.8), "
        "in parallel",
        description="Runs the sweeps in a process pool; writes OUT/<kind>_<value>/ per run, "
        "OUT/sweep_<kind>.csv and OUT/figures/sweep_<kind> (z_c(t~) and final profiles).",
    )
    s.add_argument("--sweep", choices=("Ns", "r", "both"), default="both",
                   help="which sweep [default: both]")  # fmt: skip
    s.add_argument("--Ns-values", type=float, nargs="+", default=list(SWEEPS["Ns"]),
                   help=f"N_s values (at r = 1.5) [default {' '.join(map(str, SWEEPS['Ns']))}]")  # fmt: skip
    s.add_argument("--r-values", type=float, nargs="+", default=list(SWEEPS["r"]),
                   help=f"r values (at N_s = 1) [default {' '.join(map(str, SWEEPS['r']))}]")  # fmt: skip
    s.add_argument("--workers", type=int, default=None,
                   help="processes [default: the number of CPUs]")  # fmt: skip
    s.add_argument("--run-figures", action="store_true",
                   help="also draw the four figures of every run (slower)")  # fmt: skip
    _common(s, sweep=True)
    s.set_defaults(func=_sweep_command)
