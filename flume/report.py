"""``report.html`` for one run and for a campaign: static, offline, opened in any browser.

The pages hold tables (results, flow numbers, aggregates), the figures (PNG linked relatively, with
their PDF next to them, so the folder can be moved or archived as a whole) and the settings used.
When the folder holds a model prediction or a fit of beta in ``model/`` (``python -m model
predict|fit``, which ``flume demo`` runs), the page shows its figures and its slope and time beside
the measured ones.
No script, no external resource: the pages render without a network.
"""

from __future__ import annotations

import html
import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pandas as pd

from flume.plots import caption, figure_stems
from flume.rundir import RunDir, atomic_write, read_json

__all__ = ["write_campaign_report", "write_run_report"]

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;margin:2em auto;max-width:1100px;
color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right}th{background:#f2f2f2}
td.l,th.l{text-align:left}
figure{display:inline-block;margin:.6em;vertical-align:top;max-width:520px}
figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.8em;color:#444}
.bad{color:#b00020;font-weight:bold}.ok{color:#1b5e20}pre{background:#f7f7f7;padding:.6em;
font-size:.75em;overflow:auto;max-height:30em}.meta{color:#666;font-size:.85em}
"""

#: SI units of the ``numbers.json`` fields (``flume.hydraulics.FlowNumbers``)
FLOW_NUMBER_UNITS = {
    "U_w": "m/s",
    "R_h": "m",
    "R_hb": "m",
    "u_star": "m/s",
    "w_s": "m/s",
    "f": "-",
    "f_w": "-",
    "Re": "-",
    "Fr": "-",
    "Rouse": "-",
    "Shields": "-",
    "Shields_std": "-",
}

#: results shown first in a run report: key, label, unit
RUN_KEYS = [
    ("t_end_s", "t_end", "s"),
    ("reached_bed_line", "reached the bed line", ""),
    ("end_reason", "end of the track", ""),
    ("plateau_end_s", "plateau end", "s"),
    ("plateau_duration_s", "plateau duration", "s"),
    ("tan_alpha", "tan(alpha)", "–"),
    ("tan_alpha_se", "tan(alpha) standard error", "–"),
    ("tan_alpha_r2", "r² of the slope fit", "–"),
    ("alpha_deg", "alpha", "°"),
    ("fit_range_s", "fit range", "s"),
    ("initial_depth_mm", "initial depth", "mm"),
    ("initial_depth_ds", "initial depth", "d_s"),
    ("initial_regime", "regime at the initial depth", ""),
    ("initial_I_s", "I_s at the initial depth", "–"),
    ("position_step_s", "display step", "s"),
]


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return ", ".join(_fmt(x) for x in v)
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    return str(v)


def _fmt_se(v: Any) -> str:
    """A standard error: two significant digits."""
    return f"{v:.2g}" if isinstance(v, float) and math.isfinite(v) else _fmt(v)


def _e(v: Any) -> str:
    return html.escape(_fmt(v))


def _kv_table(rows: list[tuple[str, Any, str]]) -> str:
    body = "".join(
        f"<tr><th class='l'>{html.escape(k)}</th><td>{_e(v)}</td><td class='l'>{html.escape(u)}</td></tr>"
        for k, v, u in rows
    )
    return f"<table>{body}</table>"


def _warnings(items: list[Any]) -> str:
    """A paragraph of warnings, escaped, one per line."""
    return "<p class='bad'>" + "<br>".join(html.escape(str(w)) for w in items) + "</p>"


def _df_table(df: pd.DataFrame, *, links: dict[str, str] | None = None) -> str:
    if df is None or df.empty:
        return "<p>none</p>"
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    rows = []
    for _, r in df.iterrows():
        cells = []
        for c in df.columns:
            text = _e(r[c].item() if hasattr(r[c], "item") else r[c])
            if links and c == "name" and str(r[c]) in links:
                text = f"<a href='{html.escape(links[str(r[c])])}'>{text}</a>"
            cls = " class='l'" if isinstance(r[c], str) else ""
            cells.append(f"<td{cls}>{text}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def _figures(root: Path, fig_dir: Path, stems: list[str]) -> str:
    """Every PNG of ``fig_dir``: the registered ``stems`` first in registry order (numbered
    figures such as ``track_overlay_000123`` with their stem), then the others by name."""
    if not fig_dir.is_dir():
        return "<p>no figures</p>"
    pngs = {p.stem: p for p in fig_dir.glob("*.png")}

    def rank(stem: str) -> tuple[int, str]:
        base = stem.rsplit("_", 1)[0] if stem.rsplit("_", 1)[-1].isdigit() else stem
        return (stems.index(base) if base in stems else len(stems), stem)

    out = []
    for stem in sorted(pngs, key=rank):
        rel = pngs[stem].relative_to(root).as_posix()
        pdf = pngs[stem].with_suffix(".pdf")
        pdf_link = (
            f" <a href='{html.escape(pdf.relative_to(root).as_posix())}'>PDF</a>"
            if pdf.is_file()
            else ""
        )
        cap = html.escape(caption(stem) or stem.replace("_", " "))
        out.append(
            f"<figure><a href='{html.escape(rel)}'><img src='{html.escape(rel)}' "
            f"alt='{html.escape(stem)}'></a><figcaption>{cap}{pdf_link}</figcaption></figure>"
        )
    return "\n".join(out) or "<p>no figures</p>"


def _page(title: str, body: str) -> str:
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1><p class='meta'>written {stamp} by flume</p>{body}"
        "</body></html>\n"
    )


def _write(path: Path, text: str) -> Path:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def _csv_or_none(path: Path) -> pd.DataFrame | None:
    try:
        return pd.read_csv(path)
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return None


def _model_section(root: Path, folder: Path, measured: dict[str, Any]) -> str:
    """The model's prediction and fit of beta found in ``folder`` (``python -m model predict|fit``
    outputs), beside the measured slope and time of ``measured`` (a run's summary.json, or the
    campaign's means); empty if ``folder`` holds neither."""
    pred = read_json(folder / "prediction.json", default={})
    fit = read_json(folder / "fit.json", default={})
    if not pred and not fit:
        return ""
    parts = ["<h2>Intruder model</h2>"]
    if pred:
        p = pred.get("parameters") or {}
        inputs = pred.get("inputs") or {}
        parts.append(
            f"<p>Prediction by <code>python -m model predict</code>: closure "
            f"{_e(p.get('closure'))}, beta = {_e(p.get('beta'))}, start "
            f"{_e((inputs.get('start') or {}).get('source'))}, profile {_e(inputs.get('profile'))}."
            "</p>"
        )
        parts.append(
            "<table><tr><th class='l'>quantity</th><th>measured</th><th>model</th>"
            "<th class='l'>unit</th></tr>"
            + "".join(
                f"<tr><th class='l'>{html.escape(k)}</th><td>{_e(m)}</td><td>{_e(v)}</td>"
                f"<td class='l'>{html.escape(u)}</td></tr>"
                for k, m, v, u in [
                    ("rise slope dz/dx", measured.get("tan_alpha"), pred.get("slope_dz_dx"), "–"),
                    (
                        "mean measured slope (the runs compared)",
                        inputs.get("mean_measured_slope_dz_dx"),
                        None,
                        "–",
                    ),
                    (
                        "time to the bed line",
                        measured.get("segregation_time_s"),
                        pred.get("duration_s"),
                        "s",
                    ),
                    (
                        "reached the bed line",
                        measured.get("reached_bed_line"),
                        pred.get("reached_bed_line"),
                        "",
                    ),
                ]
            )
            + "</table>"
        )
        if pred.get("warnings"):
            parts.append(_warnings(pred["warnings"]))
    if fit:
        est, err = fit.get("estimates") or {}, fit.get("stderr") or {}
        parts.append(
            f"<h3>Fit of beta ({_e(fit.get('n_runs'))} repetition(s), closure "
            f"{_e(fit.get('closure'))})</h3>"
            + _kv_table(
                [
                    (f"{k} (± standard error)", f"{_fmt(v)} ± {_fmt_se(err.get(k))}", "–")
                    for k, v in est.items()
                ]
                + [
                    ("uncertainty from", fit.get("uncertainty_method"), ""),
                    ("rms residual", fit.get("rms_residual_mm"), "mm"),
                    ("points fitted", fit.get("n_points"), ""),
                    ("converged", fit.get("success"), ""),
                ]
            )
        )
    parts.append(_figures(root, folder / "figures", figure_stems("model")))
    return "".join(parts)


def write_run_report(run_dir: RunDir | str | Path) -> Path:
    """Write ``RUN/report.html``: results, flow numbers, stage errors, every figure, settings.

    Returns
    -------
    Path
        The report file.
    """
    root = run_dir.path if isinstance(run_dir, RunDir) else Path(run_dir).expanduser().resolve()
    if not root.is_dir():
        raise FileNotFoundError(f"run directory {root} does not exist")
    s = read_json(root / "summary.json", default={})
    num = read_json(root / "numbers.json", default={})
    lines = read_json(root / "lines.json", default={})
    settings = read_json(root / "settings.json", default={})
    name = s.get("name") or (settings.get("experiment") or {}).get("name") or root.name
    parts = []
    errors = s.get("stage_errors") or {}
    if errors:
        items = "".join(
            f"<li><b>{html.escape(k)}</b>: {html.escape(str(v))}</li>" for k, v in errors.items()
        )
        parts.append(f"<h2 class='bad'>Stage errors</h2><ul>{items}</ul>")
    bad = s.get("bad_frames") or {}
    if bad.get("count"):
        listed = ", ".join(str(f) for f in bad.get("frames", [])[:50])
        parts.append(
            f"<p class='bad'>{int(bad['count'])} unreadable frame(s) left out as gaps "
            f"(bad_frames = skip, at most {bad.get('max')}): {html.escape(listed)}</p>"
        )
    parts.append("<h2>Trajectory statistics</h2>")
    parts.append(_kv_table([(lab, s.get(k), u) for k, lab, u in RUN_KEYS if k in s]))
    if s.get("msd"):
        parts.append("<h3>MSD log-log slopes</h3>" + _df_table(pd.DataFrame(s["msd"])))
    if s.get("stats_warnings"):
        parts.append(_warnings(s["stats_warnings"]))
    vel = [(f"velocity_fit.{k}", v, "") for k, v in (s.get("velocity_fit") or {}).items()]
    vel += [(f"inertial_band.{k}", v, "mm") for k, v in (s.get("inertial_band") or {}).items()]
    if vel:
        parts.append("<h2>Granular velocity profile</h2>" + _kv_table(vel))
    if lines:
        parts.append(
            "<h2>Lines</h2>"
            + _kv_table(
                [
                    ("water depth h_w", lines.get("h_w_mm"), "mm"),
                    ("bed line h_b", lines.get("h_b_mm"), "mm"),
                ]
            )
        )
        if lines.get("warnings"):
            parts.append(_warnings(lines["warnings"]))
    if num:
        rows = [
            (k, v, FLOW_NUMBER_UNITS.get(k, ""))
            for k, v in num.items()
            if not isinstance(v, dict | list)
        ]
        parts.append("<h2>Flow numbers</h2>" + _kv_table(rows))
        if num.get("warnings"):
            parts.append(_warnings(num["warnings"]))
    stages = figure_stems("lines", "track", "velocity", "stats")
    parts.append("<h2>Figures</h2>" + _figures(root, root / "figures", stages))
    parts.append(_model_section(root, root / "model", s))
    if s.get("stage_seconds"):
        parts.append(
            "<h2>Stage times</h2>" + _kv_table([(k, v, "s") for k, v in s["stage_seconds"].items()])
        )
    parts.append(
        "<h2>Settings</h2><details><summary>settings.json (experiment, versions, stage "
        "options)</summary><pre>" + html.escape(json.dumps(settings, indent=2)) + "</pre></details>"
    )
    # The pipeline marks a run finished after its report; a report written during the run only
    # knows whether a stage failed so far.
    status = s.get("finished")
    if status is None or (status is False and not errors):
        status = not errors
    head = (
        f"<p class='{'ok' if status else 'bad'}'>"
        f"{'all stages succeeded' if status else 'some stages failed'}</p>"
    )
    return _write(root / "report.html", _page(f"Run {name}", head + "".join(parts)))


def write_campaign_report(out_dir: str | Path) -> Path:
    """Write ``OUT/report.html`` of a campaign from its tables, summary and figures.

    Returns
    -------
    Path
        The report file.
    """
    root = Path(out_dir).expanduser().resolve()
    summ = read_json(root / "campaign_summary.json", default={})
    table = _csv_or_none(root / "campaign.csv")
    agg = _csv_or_none(root / "configurations.csv")
    parts = []
    failed = summ.get("failed") or {}
    if failed:
        items = "".join(
            f"<li><b>{html.escape(k)}</b>: {html.escape(str(v))}</li>" for k, v in failed.items()
        )
        parts.append(f"<h2 class='bad'>{len(failed)} recording(s) failed</h2><ul>{items}</ul>")
    parts.append(
        "<h2>Campaign</h2>"
        + _kv_table(
            [
                ("campaign folder", summ.get("campaign"), ""),
                ("experiment files", summ.get("n_entries"), ""),
                ("finished repetitions", summ.get("n_finished"), ""),
                ("processed in this call", len(summ.get("processed") or []), ""),
                ("finished before (kept)", len(summ.get("skipped_finished") or []), ""),
                ("worker processes", summ.get("jobs"), ""),
                ("Dask scheduler", summ.get("scheduler"), ""),
                ("total time", summ.get("total_seconds"), "s"),
            ]
        )
    )
    lin = summ.get("linear_trajectories") or {}
    parts.append(
        "<h2>Linear trajectories (all repetitions)</h2>"
        + _kv_table(
            [
                ("number", lin.get("n"), ""),
                ("mean tan(alpha)", lin.get("tan_alpha_mean"), "–"),
                ("standard deviation", lin.get("tan_alpha_std"), "–"),
                ("alpha", lin.get("alpha_deg"), "°"),
                ("counted if r² ≥", lin.get("r2_min"), ""),
            ]
        )
    )
    parts.append(
        "<h2>Per configuration</h2><p>t_end over the repetitions that reached the bed line "
        "with an initial depth (in d_s below the bed line) inside the window; slopes over "
        "every repetition with a fitted rise.</p>" + _df_table(agg)
    )
    links = {}
    if table is not None and "run_dir" in table:
        links = {
            str(n): f"{d}/report.html"
            for n, d in zip(table["name"], table["run_dir"])
            if (root / d / "report.html").is_file()
        }
    parts.append("<h2>Repetitions</h2>" + _df_table(table, links=links))
    # The configuration figures of chapter IV (t_end and slope against r, the linear trajectories)
    # first, then the others.
    key = ["campaign_t_end", "campaign_slope", "campaign_linear"]
    stems = key + [k for k in figure_stems("campaign") if k not in key]
    parts.append(
        "<h2>Figures</h2><p>t_end and tan(alpha) against the size ratio and every linear "
        "trajectory (thesis figs. IV.8–IV.10), then the trajectories, approach and MSD.</p>"
        + _figures(root, root / "figures", stems)
    )
    means = {"tan_alpha": lin.get("tan_alpha_mean")}
    parts.append(_model_section(root, root / "model", means))
    parts.append(
        "<h2>Settings</h2>"
        + _kv_table([("initial-depth windows", summ.get("depth_windows_ds"), "d_s")])
        + "<details><summary>campaign_summary.json</summary><pre>"
        + html.escape(json.dumps(summ, indent=2))
        + "</pre></details>"
    )
    return _write(root / "report.html", _page("Campaign report", "".join(parts)))
