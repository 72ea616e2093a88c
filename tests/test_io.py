"""The recording reader on every source type, made on the fly."""

import cv2
import numpy as np
import pytest

from flume.io import FrameReadError, Recording


def _frames(n=7, shape=(40, 60), dtype=np.uint8, seed=0):
    rng = np.random.default_rng(seed)
    hi = 255 if dtype == np.uint8 else 4095
    return [rng.integers(0, hi, size=shape).astype(dtype) for _ in range(n)]


def _write_folder(folder, frames, ext="png"):
    folder.mkdir()
    for i, f in enumerate(frames):
        # names that sort wrongly as plain strings (img_10 before img_2)
        assert cv2.imwrite(str(folder / f"img_{i}.{ext}"), f)
    return folder


@pytest.mark.parametrize("ext", ["png", "tif", "bmp"])
def test_folder_natural_sort_and_random_access(tmp_path, ext):
    frames = _frames(12)
    rec = Recording(_write_folder(tmp_path / "f", frames, ext))
    assert len(rec) == 12
    assert rec.kind == "images"
    for i in (0, 2, 10, 11, -1):
        np.testing.assert_array_equal(rec[i], frames[i])
    np.testing.assert_array_equal(rec.read(10), frames[10])


def test_jpeg_folder_reads_grey(tmp_path):
    folder = tmp_path / "j"
    folder.mkdir()
    colour = np.dstack([np.full((30, 40), v, np.uint8) for v in (50, 100, 150)])
    cv2.imwrite(str(folder / "a_1.jpg"), colour)
    rec = Recording(folder)
    assert rec[0].ndim == 2 and rec[0].dtype == np.uint8


def test_glob_and_roi(tmp_path):
    frames = _frames(5)
    _write_folder(tmp_path / "g", frames)
    (tmp_path / "g" / "notes.txt").write_text("not a frame")
    rec = Recording(tmp_path / "g" / "img_*.png", roi=(10, 5, 30, 25))
    assert len(rec) == 5 and rec.shape == (20, 20) and rec.roi_offset == (10, 5)
    np.testing.assert_array_equal(rec[3], frames[3][5:25, 10:30])


def test_multipage_tiff(tmp_path):
    frames = _frames(6)
    path = tmp_path / "stack.tif"
    assert cv2.imwritemulti(str(path), frames)
    rec = Recording(path)
    assert rec.kind == "tiff" and len(rec) == 6
    np.testing.assert_array_equal(rec[4], frames[4])


def test_16_bit_frames_scaled_by_bit_depth(tmp_path):
    frames = _frames(3, dtype=np.uint16)  # a 12-bit camera
    frames[0][0, 0] = 4095
    rec = Recording(_write_folder(tmp_path / "s", frames, "png"))
    out = rec[1]
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, (frames[1] >> 4).astype(np.uint8))


def test_video(tmp_path):
    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 130.0, (64, 48), False)
    assert writer.isOpened()
    levels = [20 * i + 10 for i in range(10)]
    for v in levels:
        writer.write(np.full((48, 64), v, np.uint8))
    writer.release()
    rec = Recording(path)
    assert rec.kind == "video" and len(rec) == 10 and rec.native_fps == pytest.approx(130.0)
    assert abs(int(rec[7].mean()) - levels[7]) <= 3  # random access (lossy codec)
    got = [abs(int(f.mean()) - levels[i]) <= 3 for i, f in rec.iter_frames(step=3)]
    assert got == [True] * 4


def test_iteration_matches_random_access(tmp_path):
    frames = _frames(9)
    rec = Recording(_write_folder(tmp_path / "i", frames))
    seen = [(i, f) for i, f in rec.iter_frames(1, 9, 2)]
    assert [i for i, _ in seen] == [1, 3, 5, 7]
    for i, f in seen:
        np.testing.assert_array_equal(f, frames[i])
    chunks = list(rec.iter_chunks(chunk_size=4))
    assert [len(ix) for ix, _ in chunks] == [4, 4, 1]
    np.testing.assert_array_equal(chunks[1][1][2], frames[6])


def test_missing_and_unreadable_frames_are_named(tmp_path):
    frames = _frames(4)
    folder = _write_folder(tmp_path / "m", frames)
    rec = Recording(folder)
    (folder / "img_2.png").unlink()
    with pytest.raises(FrameReadError, match=r"frame 2 .*img_2\.png.* is missing"):
        rec[2]
    (folder / "img_3.png").write_bytes(b"garbage")
    with pytest.raises(FrameReadError, match=r"frame 3 .*cannot be read"):
        list(rec.iter_frames(start=3))


def test_bad_sources(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Recording(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no image"):
        Recording(tmp_path / "empty")
    folder = _write_folder(tmp_path / "r", _frames(2))
    with pytest.raises(FrameReadError, match="ROI"):
        Recording(folder, roi=(0, 0, 100, 10))
    with pytest.raises(IndexError, match="out of range"):
        Recording(folder)[5]


def test_shape_mismatch_named(tmp_path):
    folder = _write_folder(tmp_path / "x", _frames(2))
    cv2.imwrite(str(folder / "img_2.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(FrameReadError, match=r"frame 2 .* expected 60x40"):
        Recording(folder)[2]


def test_large_folder_is_stored_compactly(tmp_path):
    from flume.io import _FileList

    names = [f"cam_{i:07d}.png" for i in range(200_000)]
    files = _FileList(tmp_path, names)
    assert files._names is None and files._numbers.nbytes == 8 * 200_000
    assert files[123_456].name == "cam_0123456.png"


def test_real_frames(real_frame_glob):
    rec = Recording(real_frame_glob)
    assert len(rec) == 20 and rec.shape == (320, 1280) and rec[0].dtype == np.uint8


def test_long_multipage_tiff_random_access_is_direct(tmp_path):
    import time

    import tifffile

    stack = np.random.default_rng(1).integers(0, 255, size=(3000, 16, 24), dtype=np.uint8)
    path = tmp_path / "long.tif"
    tifffile.imwrite(path, stack)
    rec = Recording(path)
    assert len(rec) == 3000
    rec[0]
    t0 = time.perf_counter()
    first = rec[1]
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    last = rec[2999]
    t_last = time.perf_counter() - t0
    np.testing.assert_array_equal(first, stack[1])
    np.testing.assert_array_equal(last, stack[2999])
    # no walk over the page chain: a late page costs about what an early one does
    assert t_last < 20 * t_first + 2e-3


def test_array_recording_streams_like_a_recording():
    from flume.io import ArrayRecording

    frames = _frames(7)
    rec = ArrayRecording(frames)
    assert len(rec) == 7 and rec.shape == (40, 60) and rec.roi_offset == (0, 0)
    np.testing.assert_array_equal(rec[-1], frames[6])
    assert [i for i, _ in rec.iter_frames(1, 7, 3)] == [1, 4]
    made = ArrayRecording(lambda i: frames[i % 7], 20, name="<scene>")
    np.testing.assert_array_equal(made[15], frames[1])
    with pytest.raises(IndexError, match="<scene>: frame 20"):
        made[20]
    with pytest.raises(ValueError, match="n_frames is required"):
        ArrayRecording(lambda i: frames[0])
    with pytest.raises(ValueError, match="expected 2-D uint8"):
        ArrayRecording([np.zeros((4, 4), np.float32)])


def test_tiff_folder_decoded_by_tifffile_like_opencv(tmp_path):
    """Single-page TIFF files go through tifffile (faster than cv2.imread); the frames are the
    same as OpenCV's grey decode, colour files included, and damage is named."""
    frames = _frames(5)
    folder = _write_folder(tmp_path / "t", frames, "tif")
    colour = np.dstack([frames[0], frames[1], frames[2]])
    cv2.imwrite(str(tmp_path / "colour.tif"), colour)
    rec = Recording(folder)
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(rec[i], f)
    grey = Recording(tmp_path / "colour.tif")
    bgr = cv2.imread(str(tmp_path / "colour.tif"), cv2.IMREAD_UNCHANGED)  # as before
    np.testing.assert_array_equal(grey[0], cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    data = (folder / "img_3.tif").read_bytes()
    (folder / "img_3.tif").write_bytes(data[: len(data) // 3])
    with pytest.raises(FrameReadError, match=r"frame 3 .*img_3\.tif.* cannot be read"):
        rec[3]
    (folder / "img_4.tif").unlink()
    with pytest.raises(FrameReadError, match=r"frame 4 .*img_4\.tif.* is missing"):
        rec[4]


@pytest.mark.parametrize(
    "dtype, byteorder", [(np.uint8, "<"), (np.uint16, "<"), (np.uint16, ">"), (np.uint8, ">")]
)
def test_tiff_folder_layout_read_once_gives_tifffile_frames(tmp_path, dtype, byteorder):
    """A folder of uncompressed TIFF files is read with the layout of its first file (parsed
    once, then one read per file): the frames are tifffile's, bit for bit, and every file
    whose bytes outside the pixels differ (another tag, size, compression, a damaged file)
    goes through tifffile, with the same frames or the same named error."""
    import tifffile

    frames = _frames(8, shape=(30, 50), dtype=dtype, seed=3)
    folder = tmp_path / "t"
    folder.mkdir()
    for i, f in enumerate(frames):
        tifffile.imwrite(folder / f"img_{i:02d}.tif", f, byteorder=byteorder, rowsperstrip=7)
    # frames the layout must not take: another description tag, a compressed file, a file one
    # row taller (its pixel count differs)
    tifffile.imwrite(folder / "img_05.tif", frames[5], byteorder=byteorder, description="x")
    tifffile.imwrite(folder / "img_06.tif", frames[6], byteorder=byteorder, compression="zlib")
    tall = np.vstack([frames[7], frames[7][:1]])
    tifffile.imwrite(folder / "img_07.tif", tall, byteorder=byteorder)
    rec = Recording(folder)
    assert rec._layout is not None  # the first file's layout is reused

    def tifffile_frame(i):
        ref = tifffile.imread(folder / f"img_{i:02d}.tif")
        if ref.dtype == np.uint16:  # the reader's grey conversion, on tifffile's frame
            ref = np.clip(ref >> rec._bit_shift, 0, 255).astype(np.uint8)
        return ref

    for i in range(7):
        np.testing.assert_array_equal(rec[i], tifffile_frame(i))
    assert rec._layout.read(folder / "img_05.tif") is None  # a tag differs: tifffile reads it
    assert rec._layout.read(folder / "img_06.tif") is None
    with pytest.raises(FrameReadError, match=r"frame 7 .*img_07\.tif.* is 50x31 px"):
        rec[7]
    data = (folder / "img_03.tif").read_bytes()
    (folder / "img_03.tif").write_bytes(data[:-5])  # truncated in its last bytes
    with pytest.raises(FrameReadError, match=r"frame 3 .*img_03\.tif.* cannot be read"):
        rec[3]
    (folder / "img_04.tif").write_bytes(data + b"\0")  # one byte longer: not the layout
    assert rec._layout.read(folder / "img_04.tif") is None
    np.testing.assert_array_equal(rec[4], tifffile_frame(4))  # tifffile read it
    (folder / "img_02.tif").unlink()
    with pytest.raises(FrameReadError, match=r"frame 2 .*img_02\.tif.* is missing"):
        rec[2]


def test_tiff_folder_without_a_plain_layout_is_read_by_tifffile(tmp_path):
    """A first file that is compressed (or tiled, or multi-page) gives no layout: every file is
    decoded by tifffile as before."""
    import tifffile

    frames = _frames(3, shape=(20, 30))
    folder = tmp_path / "z"
    folder.mkdir()
    for i, f in enumerate(frames):
        tifffile.imwrite(folder / f"img_{i}.tif", f, compression="zlib")
    rec = Recording(folder)
    assert rec._layout is None
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(rec[i], f)


def test_real_ccitt_frames_fall_back_to_opencv(real_frame_glob):
    """Some real camera files are CCITT-compressed (a codec tifffile lacks without imagecodecs):
    they are decoded by OpenCV, identically."""
    import glob

    rec = Recording(real_frame_glob)
    for i, path in enumerate(sorted(glob.glob(str(real_frame_glob)))):
        np.testing.assert_array_equal(rec[i], cv2.imread(path, cv2.IMREAD_GRAYSCALE))


def _damaged_folder(tmp_path, n=200, bad=(100,)):
    frames = _frames(n, shape=(8, 12))
    folder = tmp_path / "d"
    folder.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"img_{i:04d}.tif"), f)
    for i in bad:
        data = (folder / f"img_{i:04d}.tif").read_bytes()
        (folder / f"img_{i:04d}.tif").write_bytes(data[:20])
    return folder, frames


@pytest.mark.parametrize("prefetch", [0, 4])
def test_bad_frames_skip_leaves_gaps_and_names_them(tmp_path, prefetch):
    folder, frames = _damaged_folder(tmp_path)
    rec = Recording(folder)
    with pytest.raises(FrameReadError, match=r"frame 100 .*cannot be read"):
        list(rec.iter_frames(prefetch=prefetch))
    rec = Recording(folder).set_bad_frames("skip", 0.01)
    got = dict(rec.iter_frames(prefetch=prefetch))
    assert sorted(got) == [i for i in range(200) if i != 100]
    np.testing.assert_array_equal(got[101], frames[101])
    assert list(rec.bad_frames) == [100] and "img_0100.tif" in rec.bad_frames[100]
    assert rec.read_or_skip(100) is None and rec.read_or_skip(99) is not None


def test_bad_frames_beyond_the_limit_fail_naming_them(tmp_path):
    folder, _ = _damaged_folder(tmp_path, bad=(10, 50, 120))
    rec = Recording(folder).set_bad_frames("skip", 0.01)  # 2 of 200 tolerated
    with pytest.raises(FrameReadError, match=r"3 unreadable frames \(10, 50, 120\) out of 200"):
        list(rec.iter_frames())
    with pytest.raises(ValueError, match="bad_frames"):
        rec.set_bad_frames("ignore")


def test_experiment_bad_frames_setting_reaches_the_recording(tmp_path):
    from flume.config import ConfigError, experiment_from_dict
    from flume.io import open_recording

    folder, _ = _damaged_folder(tmp_path)
    d = {
        "name": "x",
        "recording": {"source": str(folder), "fps": 100.0, "mm_per_px": 0.1},
        "flume": {"width_mm": 10.0, "slope": 0.1},
        "flow": {"water_discharge_l_s": 0.05},
        "grains": {"d_s_mm": 1.0, "d_l_mm": 2.0, "rho_p": 2500.0},
        "fluid": {},
    }
    d["recording"]["bad_frames"] = "skip"
    rec = open_recording(experiment_from_dict(d))
    assert rec.bad_frames_policy == "skip" and rec.max_bad_frames() == 2
    d["recording"]["bad_frames"] = "drop"
    with pytest.raises(ConfigError, match="bad_frames"):
        experiment_from_dict(d)
