import warnings

import pytest

from flume.config import ConfigError, describe, load_experiment


def test_good_file_loads_with_defaults_and_si(write_experiment):
    exp = load_experiment(
        write_experiment(extra_recording="roi = [0, 0, 1024, 500]\nbottom_row = 480")
    )
    assert exp.name == "Sh2W2r2.5-rep1"
    assert exp.recording.fps == 260.0
    assert exp.recording.roi == [0, 0, 1024, 500]
    assert exp.recording.bottom_row == 480.0
    assert exp.grains.d_l_m == pytest.approx(0.005)
    assert exp.flow.water_discharge_m3_s == pytest.approx(6.5e-5)
    assert exp.d_l_px == pytest.approx(80.0)
    assert exp.processing.lines.n_frames == 1000
    assert exp.processing.velocity.win_size_px == 16
    assert exp.source_path == exp.path.parent / "frames"
    assert exp.to_dict()["grains"]["phi_max"] == 0.61


def test_processing_table_overrides(write_experiment):
    exp = load_experiment(write_experiment(extra="[processing.lines]\nn_frames = 50\n"))
    assert exp.processing.lines.n_frames == 50
    assert exp.processing.velocity.vector_position == "feature"
    extra = '[processing.velocity]\nvector_position = "window-centroid"\n'
    assert load_experiment(write_experiment(extra=extra)).processing.velocity.vector_position == (
        "window-centroid"
    )
    with pytest.raises(ConfigError, match=r"vector_position = 'centre'; expected one of"):
        load_experiment(
            write_experiment(extra='[processing.velocity]\nvector_position = "centre"\n')
        )


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("fps = 260.0", "fps = -260.0", r"recording\.fps = -260.0 \[frames/s\] is out of range"),
        ("slope = 0.10", "slope = 1.5", r"flume\.slope = 1.5"),
        ("rho_p = 2500.0", "rho_p = 900.0", r"not heavier than fluid"),
        ("phi_max = 0.61", "phi_max = 0.8", r"grains\.phi_max = 0.8 .* expected <= 0.74"),
        ("fps = 260.0", 'fps = "fast"', r"recording\.fps \[frames/s\] must be a number"),
        ("d_s_mm = 2.0", "d_s_mn = 2.0", r"unknown key\(s\) grains\.d_s_mn"),
        ("d_s_mm = 2.0\n", "", r"missing required key 'grains\.d_s_mm'"),
        ('flow = "left-to-right"', 'flow = "upwards"', r"recording\.flow = 'upwards'"),
        ("[fluid]", "[fluids]", r"unknown key\(s\) fluids"),
    ],
)
def test_bad_files_give_clear_errors(write_experiment, old, new, match):
    path = write_experiment()
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match) as info:
        load_experiment(path)
    assert str(path) in str(info.value)


def test_bad_roi(write_experiment):
    with pytest.raises(ConfigError, match=r"recording\.roi"):
        load_experiment(write_experiment(extra_recording="roi = [10, 0, 5, 500]"))


def test_missing_source_and_file(write_experiment, tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_experiment(write_experiment(source="nowhere/"))
    with pytest.raises(FileNotFoundError, match=r"nothere\.toml"):
        load_experiment(tmp_path / "nothere.toml")


def test_not_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_experiment(p)


def test_intruder_smaller_than_bed_warns(write_experiment):
    path = write_experiment()
    path.write_text(path.read_text().replace("d_l_mm = 5.0", "d_l_mm = 1.0"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_experiment(path)
    assert any("smaller than d_s_mm" in str(w.message) for w in caught)


def test_describe_lists_units():
    rows = {key: unit for key, unit, _default, _doc in describe()}
    assert rows["recording.fps"] == "frames/s"
    assert rows["grains.d_s_mm"] == "mm"
    assert "processing.velocity.win_size_px" in rows
