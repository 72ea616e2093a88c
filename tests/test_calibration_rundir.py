import json
import os

import numpy as np
import pandas as pd
import pytest

from flume.calibration import Calibration
from flume.config import load_experiment
from flume.rundir import OutputExistsError, RunDir, atomic_write


def test_calibration_from_bottom_row_and_flow_direction(write_experiment):
    exp = load_experiment(write_experiment(extra_recording="bottom_row = 480"))
    cal = Calibration.from_experiment(exp, frame_width_px=1024, bed_row_px=280.0)
    assert cal.z_mm(480.0) == pytest.approx(0.0)
    assert cal.h_b_mm == pytest.approx(200 * 0.0625)
    assert cal.depth_mm(300.0) == pytest.approx(20 * 0.0625)
    assert cal.x_mm(16.0) == pytest.approx(1.0)
    assert cal.u_m_s(2.0) == pytest.approx(2 * 0.0625e-3 * 260)
    rtl = Calibration(0.1, 100.0, -1, 1000, 500.0, 300.0)
    assert rtl.x_mm(999.0) == pytest.approx(0.0)  # upstream edge is the right one
    assert rtl.u_m_s(-3.0) == pytest.approx(3 * 0.1e-3 * 100)  # moving left = downstream


def test_calibration_from_bed_line(write_experiment):
    exp = load_experiment(write_experiment())
    with pytest.raises(ValueError, match="bottom_row"):
        Calibration.from_experiment(exp, frame_width_px=100)
    cal = Calibration.from_experiment(exp, frame_width_px=100, bed_row_px=250.0)
    assert cal.h_b_mm == 0.0 and cal.z_mm(250.0) == 0.0
    df = pd.DataFrame({"frame": [0, 26], "x_px": [0.0, 10.0], "y_px": [250.0, 266.0]})
    out = cal.to_physical(df)
    assert "z_mm" not in df  # the input is not modified
    np.testing.assert_allclose(out["t_s"], [0.0, 0.1])
    np.testing.assert_allclose(out["depth_mm"], [0.0, 1.0])


def test_rundir_atomic_and_force(tmp_path):
    run = RunDir(tmp_path / "run")
    run.write_json("lines.json", {"h_w_mm": np.float64(8.9), "nan": float("nan")})
    assert json.loads((run / "lines.json").read_text()) == {"h_w_mm": 8.9, "nan": None}
    with pytest.raises(OutputExistsError, match="--force"):
        run.check_writable(["lines.json", "tracks.csv"])
    run.check_writable(["lines.json"], force=True)
    with pytest.raises(RuntimeError), atomic_write(run / "lines.json") as fh:
        fh.write("half")
        raise RuntimeError("interrupted")
    assert json.loads((run / "lines.json").read_text())["h_w_mm"] == 8.9  # untouched
    assert not [p for p in os.listdir(run.path) if p.endswith(".part")]


def test_summary_merge_and_settings(tmp_path, write_experiment):
    exp = load_experiment(write_experiment())
    run = RunDir(tmp_path / "run")
    run.update_summary({"velocity_fit": {"lambda_mm": 1.5}})
    run.update_summary({"t_end_s": 12.0})
    assert run.read_json("summary.json") == {"velocity_fit": {"lambda_mm": 1.5}, "t_end_s": 12.0}
    run.record_stage("track", {"mode": "intruder"}, exp)
    run.record_stage("lines", {"n_frames": 10})
    s = run.read_json("settings.json")
    assert set(s["stages"]) == {"track", "lines"}
    assert s["experiment"]["grains"]["d_l_mm"] == 5.0
    assert s["versions"]["numpy"] == np.__version__
    run.write_csv("t.csv", pd.DataFrame({"a_mm": [1.5]}))
    assert run.read_csv("t.csv")["a_mm"].iloc[0] == 1.5
    with pytest.raises(FileNotFoundError, match="run the stage"):
        run.read_csv("missing.csv")


def test_read_json_default_require_and_the_one_sanitiser(tmp_path):
    from dataclasses import dataclass
    from pathlib import Path

    from flume.rundir import read_json, sanitize_json

    run = RunDir(tmp_path / "run")
    assert run.read_json("numbers.json", default={}) == {}
    assert read_json(run / "numbers.json", default=None) is None
    with pytest.raises(FileNotFoundError):
        run.read_json("numbers.json")
    (run / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json: not valid JSON"):
        run.read_json("bad.json", default={})  # a broken file is an error, not the default
    with pytest.raises(FileNotFoundError, match=r"intruder\.csv not found.*track stage"):
        run.require("intruder.csv", "track")
    run.write_csv("intruder.csv", pd.DataFrame({"frame": [0]}))
    assert run.require("intruder.csv", "track") == run.path / "intruder.csv"

    @dataclass
    class Point:
        x_mm: float

    value = {
        "a": (np.int64(2), np.float32(0.5), np.bool_(True)),
        "b": np.array([1.0, np.nan, np.inf]),
        "c": Point(float("-inf")),
        "d": Path("/x/y"),
        np.int64(4): "key",
    }
    clean = sanitize_json(value)
    assert clean == {"a": [2, 0.5, True], "b": [1.0, None, None], "c": {"x_mm": None},
                     "d": "/x/y", 4: "key"}  # fmt: skip
    assert type(clean["a"][0]) is int and type(clean["a"][2]) is bool
    run.write_json("v.json", value)
    assert run.read_json("v.json") == {**{k: v for k, v in clean.items() if k != 4}, "4": "key"}
    with pytest.raises(TypeError, match="object"):
        sanitize_json({"x": object()})


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_writer_chunks_atomic_and_read_back(tmp_path, suffix):
    """Tracks written in chunks appear only when complete, and read back as CSV or Parquet
    wherever a table is read (RunDir.read_csv finds tracks.parquet for tracks.csv)."""
    import pandas as pd

    from flume.rundir import RunDir, TableWriter, read_table

    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    run = RunDir(tmp_path / "run")
    chunks = [
        pd.DataFrame({"frame": [i, i], "particle": [0, 1], "x_px": [0.5 * i, 1.25]})
        for i in range(5)
    ]
    w = TableWriter(run / f"tracks{suffix}")
    for c in chunks[:3]:
        w.write(c)
    assert not (run / f"tracks{suffix}").exists()  # nothing under the name before close
    for c in chunks[3:]:
        w.write(c)
    w.close()
    back = run.read_csv("tracks.csv")
    pd.testing.assert_frame_equal(back, pd.concat(chunks, ignore_index=True), check_dtype=False)
    assert run.table_exists("tracks.csv")
    with pytest.raises(ValueError, match="chunk columns"):
        with TableWriter(run / f"other{suffix}") as w2:
            w2.write(chunks[0])
            w2.write(chunks[0].rename(columns={"x_px": "y_px"}))
    assert not (run / f"other{suffix}").exists() and not list(run.path.glob(".other*"))
    with pytest.raises(FileNotFoundError, match=r"nothing\.csv does not exist"):
        read_table(run / "nothing.csv")
