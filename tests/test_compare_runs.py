"""benchmarks/compare_runs.py: values to round-off, timings and own paths left out, every
difference printed, exit status 1 on any."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location(
    "compare_runs", ROOT / "benchmarks" / "compare_runs.py"
)
compare_runs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(compare_runs)


def _run(root: Path, *, u: float, seconds: float, extra: bool = False) -> Path:
    root.mkdir(parents=True)
    pd.DataFrame(
        {"z_mm": [0.0, 1.0, 2.0], "u_m_s": [u, 0.5, float("nan")], "ok": [True] * 3}
    ).to_csv(root / "velocity_profile.csv", index=False)
    summary = {
        "lambda_mm": 1.5,
        "stage_seconds": {"lines": seconds},
        "rows": [1.0, 2.0, None],
        "water_depth_source": str(root / "lines.json"),
        "settings": {"finished_at": f"2026-01-01T00:00:{int(seconds):02d}"},
    }
    if extra:
        summary["new_key"] = 1
    (root / "summary.json").write_text(json.dumps(summary))
    return root


def test_equal_to_round_off_without_timings_and_own_paths(tmp_path, capsys):
    a = _run(tmp_path / "a", u=0.1, seconds=3.0)
    b = _run(tmp_path / "b", u=0.1 * (1 + 1e-12), seconds=9.0)
    assert compare_runs.main([str(a), str(b)]) == 0
    assert "no difference" in capsys.readouterr().out


def test_every_difference_is_printed(tmp_path, capsys):
    a = _run(tmp_path / "a", u=0.1, seconds=3.0)
    b = _run(tmp_path / "b", u=0.1 * (1 + 1e-6), seconds=3.0, extra=True)
    (b / "only_here.json").write_text("{}")
    assert compare_runs.main([str(a), str(b)]) == 1
    out = capsys.readouterr().out
    assert "velocity_profile.csv: column 'u_m_s': 1 of 3 rows differ" in out
    assert "summary.json.new_key: only in b" in out
    assert "only_here.json: only in" in out
    assert "3 difference(s)" in out
