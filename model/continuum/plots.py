"""Figures of the continuum models (thesis III.2, III.3a, III.3b, III.5, III.7, III.8).

Each function takes :class:`model.continuum.outputs.ContinuumResult` objects and writes PNG + PDF
atomically through :func:`flume.plots.style.save_figure`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flume.plots.style import new_figure, save_figure
from model.closures import ContinuumParameters, segregation_coefficients
from model.continuum.descent import fit_log_descent
from model.continuum.setup import bed_fields, make_grid

if TYPE_CHECKING:  # the outputs draw these figures: a type only, no import cycle
    from model.continuum.outputs import ContinuumResult

__all__ = [
    "plot_all",
    "plot_center_of_mass",
    "plot_coefficients",
    "plot_map",
    "plot_profiles",
    "plot_sweep",
]


def _label(res: ContinuumResult) -> str:
    return f"{res.solver}, {res.closure}"


def plot_map(res: ContinuumResult, path_without_suffix: str | Path) -> list[Path]:
    """Spatio-temporal map of phi^s(t~, z~) on a log time axis (III.2)."""
    fig, ax = new_figure(figsize=(6.0, 3.4))
    t = res.times_tilde[1:]
    # cell edges in log time: geometric midpoints
    lt = np.log(t)
    edges_t = np.exp(
        np.concatenate(
            [
                [lt[0] - 0.5 * (lt[1] - lt[0])],
                0.5 * (lt[1:] + lt[:-1]),
                [lt[-1] + 0.5 * (lt[-1] - lt[-2])],
            ]
        )
    )
    edges_z = np.concatenate(
        [res.z_tilde - 0.5 * res.dz_tilde, [res.z_tilde[-1] + 0.5 * res.dz_tilde]]
    )
    mesh = ax.pcolormesh(
        edges_t,
        edges_z,
        res.phi[1:].T,
        cmap="RdYlGn",
        vmin=0.0,
        vmax=1.0,
        shading="flat",
        rasterized=True,
    )
    ax.plot(t, res.z_c_tilde[1:], "k-", lw=0.8, label=r"$\tilde z_c$")
    ax.set_xscale("log")
    ax.set_xlabel(r"$\tilde t$")
    ax.set_ylabel(r"$\tilde z$")
    ax.set_title(f"{_label(res)}: $\\phi^s$ (N_s = {res.config.Ns:g}, r = {res.config.r:g})")
    ax.legend(loc="lower left")
    fig.colorbar(mesh, ax=ax, label=r"$\phi^s$")
    return save_figure(fig, path_without_suffix)


def plot_center_of_mass(
    results: Sequence[ContinuumResult], path_without_suffix: str | Path, fit_t_min: float = 1000.0
) -> list[Path]:
    """z~_c against ln t~ with the fit z_c = -a1 ln t~ + b over t~ >= fit_t_min (III.3a)."""
    fig, ax = new_figure()
    for res in results:
        t, zc = res.times_tilde[1:], res.z_c_tilde[1:]
        (line,) = ax.plot(t, zc, label=_label(res))
        a1, b, rng = fit_log_descent(t, zc, fit_t_min)
        if a1 is not None:
            tt = np.geomspace(rng[0], rng[1], 20)
            ax.plot(
                tt,
                -a1 * np.log(tt) + b,
                "--",
                color=line.get_color(),
                lw=0.8,
                label=f"fit: $a_1$ = {a1:.3f}, b = {b:.2f}",
            )
    ax.set_xscale("log")
    ax.set_xlabel(r"$\tilde t$")
    ax.set_ylabel(r"$\tilde z_c$")
    ax.legend()
    return save_figure(fig, path_without_suffix)


def plot_profiles(
    res: ContinuumResult, path_without_suffix: str | Path, n_show: int = 6
) -> list[Path]:
    """phi^s(z~) at a few stored times, the last bold with its maximum marked (III.3b)."""
    fig, ax = new_figure(figsize=(4.5, 4.5))
    idx = np.asarray(res.profile_index, dtype=int)
    show = np.unique(np.concatenate([[0], idx[np.linspace(0, idx.size - 1, n_show).astype(int)]]))
    for k in show[:-1]:
        ax.plot(res.phi[k], res.z_tilde, lw=0.7, alpha=0.7, label=f"t~ = {res.times_tilde[k]:.3g}")
    last = res.phi[-1]
    ax.plot(last, res.z_tilde, "k-", lw=1.6, label=f"t~ = {res.times_tilde[-1]:.3g}")
    j = int(np.argmax(last))
    ax.plot(last[j], res.z_tilde[j], "ks", label=f"max = {last[j]:.3f}")
    ax.set_xlabel(r"$\phi^s$")
    ax.set_ylabel(r"$\tilde z$")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, res.config.h_tilde)
    ax.set_title(_label(res))
    ax.legend(loc="lower right")
    return save_figure(fig, path_without_suffix)


def plot_coefficients(res: ContinuumResult, path_without_suffix: str | Path) -> list[Path]:
    """S_r and D against z~ (III.5): D for phi^s = max(phi^s) at the last time, with Chassagne
    et al.'s S_r0 I^0.85 and D_0 I^0.85 (dashed) for reference."""
    cfg = res.config
    fields = bed_fields(cfg, make_grid(cfg, res.z_tilde.size)).centres
    phi_max = float(res.phi[-1].max())
    phi = np.full(res.z_tilde.size, phi_max)
    S_r, D = segregation_coefficients(res.closure, phi, fields, cfg, res.params)
    ref = ContinuumParameters()
    S_ref, D_ref = segregation_coefficients("chassagne", phi, fields, cfg.replace(r=1.5), ref)
    fig, (a, b) = new_figure(1, 2, figsize=(7.0, 4.0), sharey=True)
    a.plot(np.abs(S_r), res.z_tilde, label=f"|S_r|, {res.closure}")
    a.plot(np.abs(S_ref), res.z_tilde, "--", label=r"$S_{r0} I^{0.85}$")
    a.set_xscale("log")
    a.set_xlabel(r"$|S_r|$")
    a.set_ylabel(r"$\tilde z$")
    a.legend()
    b.plot(D, res.z_tilde, label=f"D, {res.closure}, $\\phi^s$ = {phi_max:.2f}")
    b.plot(D_ref, res.z_tilde, "--", label=r"$D_0 I^{0.85}$")
    b.set_xscale("log")
    b.set_xlabel(r"$D$")
    b.legend()
    return save_figure(fig, path_without_suffix)


def plot_all(res: ContinuumResult, figures_dir: str | Path) -> list[Path]:
    """The four figures of one run into ``figures_dir``."""
    d = Path(figures_dir)
    fit_t_min = (res.summary.get("fit_range") or [1000.0])[0]
    return [
        *plot_map(res, d / "continuum_map"),
        *plot_center_of_mass([res], d / "continuum_zc", fit_t_min=fit_t_min),
        *plot_profiles(res, d / "continuum_profiles"),
        *plot_coefficients(res, d / "continuum_coefficients"),
    ]


def plot_sweep(
    results: Sequence[ContinuumResult],
    labels: Sequence[str],
    path_without_suffix: str | Path,
    title: str = "",
) -> list[Path]:
    """Upper panel z~_c(t~), lower panel final profiles, one curve per run (III.7, III.8)."""
    fig, (a, b) = new_figure(2, 1, figsize=(5.5, 7.0))
    for res, lab in zip(results, labels, strict=True):
        (line,) = a.plot(res.times_tilde[1:], res.z_c_tilde[1:], label=lab)
        b.plot(res.phi[-1], res.z_tilde, color=line.get_color(), label=lab)
    a.set_xscale("log")
    a.set_xlabel(r"$\tilde t$")
    a.set_ylabel(r"$\tilde z_c$")
    a.set_title(title)
    a.legend()
    b.set_xlabel(r"$\phi^s$ at the last time")
    b.set_ylabel(r"$\tilde z$")
    b.set_ylim(0, results[0].config.h_tilde)
    b.legend(loc="upper right")
    return save_figure(fig, path_without_suffix)
