"""Write a synthetic recording: frames, ``experiment.toml`` and the ``truth/`` folder.

Layout of ``out_dir``::

    experiment.toml            the toolkit's experiment description (source relative to it)
    frames/frame_000000.png    fmt="png"   (or frames.tif: multi-page TIFF; frames.avi: FFV1 video)
    truth/params.json          every SceneParams field, plus derived rows and layer count
    truth/intruder.csv         frame, t_s, x_px, y_px, x_mm, z_mm, depth_mm, diameter_px,
                               visible_fraction, stage
    truth/beads.csv            every opaque bead per frame (only if there are opaque bed beads)
    truth/lines.json           water_line / bed_line (row_mean, row_std, rows, z_mm_mean),
                               h_w_mm, h_b_mm, bottom_row, z_origin, waves
    truth/water_line_rows.npy  (n_frames, width_px) float32: water-line row per frame and column
    truth/velocity_profile.csv z_mm, depth_mm, u_m_s on a 0.05 d_s grid

Frames are streamed to disk one at a time. ``experiment.toml`` is written last, so its presence
means the recording is complete.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import cv2
import numpy as np

from flume.progress import progress_bar
from flume.rundir import atomic_write, write_csv

from .params import SceneParams
from .scene import Scene

__all__ = ["FORMATS", "experiment_toml", "write_recording"]

log = logging.getLogger(__name__)

FORMATS = ("png", "tiff", "avi")
_SOURCES = {"png": "frames/", "tiff": "frames.tif", "avi": "frames.avi"}


def experiment_toml(p: SceneParams, source: str) -> str:
    """The ``experiment.toml`` text of a scene (only keys the toolkit's loader knows)."""

    def f(v: float) -> str:
        return repr(float(v))

    lines = [
        f"name = {json.dumps(p.name)}",
        "",
        "[recording]",
        f"source = {json.dumps(source)}",
        f"fps = {f(p.fps)}",
        f"mm_per_px = {f(p.mm_per_px)}",
        f"flow = {json.dumps(p.flow)}",
        f"roi = [0, 0, {int(p.width_px)}, {int(p.height_px)}]",
    ]
    if p.bottom_visible:
        lines.append(f"bottom_row = {f(p.bottom_row_px)}")
    lines += [
        "",
        "[flume]",
        f"width_mm = {f(p.flume_width_mm)}",
        f"slope = {f(p.slope)}",
        "",
        "[flow]",
        f"water_discharge_l_s = {f(p.water_discharge_l_s)}",
        f"sediment_discharge_kg_h = {f(p.sediment_discharge_kg_h)}",
        "",
        "[grains]",
        f"d_s_mm = {f(p.d_s_mm)}",
        f"d_l_mm = {f(p.d_l_mm)}",
        f"rho_p = {f(p.rho_p)}",
        f"phi_max = {f(p.phi_max)}",
        "",
        "[fluid]",
        f"rho_f = {f(p.rho_f)}",
        f"nu = {f(p.nu)}",
        "",
    ]
    return "\n".join(lines)


def _atomic_text(path: Path, text: str) -> None:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text)


class _FrameSink:
    """Streams frames to a PNG folder, a multi-page TIFF or an AVI file."""

    def __init__(self, out: Path, fmt: str, p: SceneParams) -> None:
        self.fmt = fmt
        self.out = out
        if fmt == "png":
            (out / "frames").mkdir(parents=True, exist_ok=True)
        elif fmt == "tiff":
            import tifffile  # scikit-image's dependency; imported only when needed

            nbytes = p.n_frames * p.width_px * p.height_px * p.bit_depth // 8
            # classic TIFF (readable everywhere) unless the file would exceed its 4 GB limit
            self.tw = tifffile.TiffWriter(out / "frames.tif", bigtiff=nbytes > 3_500_000_000)
        elif fmt == "avi":
            if p.bit_depth != 8:
                raise ValueError(
                    f"write_recording: fmt='avi' needs bit_depth=8, got bit_depth={p.bit_depth}; "
                    "use fmt='png' or 'tiff' for 16-bit frames"
                )
            size = (int(p.width_px), int(p.height_px))
            # FFV1 is lossless; MJPG is the fallback if this OpenCV build lacks it
            for code in ("FFV1", "MJPG"):
                vw = cv2.VideoWriter(
                    str(out / "frames.avi"), cv2.VideoWriter_fourcc(*code), p.fps, size, False
                )
                if vw.isOpened():
                    self.codec = code
                    break
            else:
                raise ValueError(f"{out / 'frames.avi'}: OpenCV cannot open an FFV1 or MJPG writer")
            self.vw = vw

    def write(self, i: int, img: np.ndarray) -> None:
        if self.fmt == "png":
            path = self.out / "frames" / f"frame_{i:06d}.png"
            if not cv2.imwrite(str(path), img):
                raise OSError(f"{path}: cv2.imwrite failed")
        elif self.fmt == "tiff":
            self.tw.write(img, photometric="minisblack", contiguous=False)
        else:
            self.vw.write(img)

    def close(self) -> None:
        if self.fmt == "tiff":
            self.tw.close()
        elif self.fmt == "avi":
            self.vw.release()


def _clear(out: Path) -> None:
    """Remove what a previous write_recording put in ``out`` (used with ``force=True``)."""
    for name in ("frames", "truth"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in ("frames.tif", "frames.avi", "experiment.toml"):
        if (out / name).exists():
            (out / name).unlink()


def write_recording(
    params: SceneParams | Scene,
    out_dir: str | os.PathLike,
    fmt: str = "png",
    progress: bool = True,
    force: bool = False,
) -> Path:
    """Render every frame of a scene to ``out_dir`` with its ``experiment.toml`` and truth.

    Parameters
    ----------
    params : SceneParams or Scene
        The scene (a :class:`Scene` is used as is, saving the construction).
    out_dir : path
        Output folder; created if missing.
    fmt : {"png", "tiff", "avi"}
        Frame container: a folder of PNG files, one multi-page TIFF, or an FFV1 (lossless) AVI.
    progress : bool
        Show a tqdm progress bar.
    force : bool
        Overwrite a non-empty ``out_dir`` (its previous frames and truth are removed).

    Returns
    -------
    Path
        The ``experiment.toml`` written.

    Raises
    ------
    ValueError
        Unknown ``fmt``, or 16-bit frames requested as AVI.
    FileExistsError
        ``out_dir`` is not empty and ``force`` is False.
    """
    if fmt not in FORMATS:
        raise ValueError(f"write_recording: fmt={fmt!r}; expected one of {FORMATS}")
    scene = params if isinstance(params, Scene) else Scene(params)
    p = scene.params
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        if not force:
            raise FileExistsError(f"{out} is not empty; pass force=True (--force) to overwrite it")
        _clear(out)
    out.mkdir(parents=True, exist_ok=True)
    truth = out / "truth"
    truth.mkdir(exist_ok=True)

    rows = np.lib.format.open_memmap(
        truth / "water_line_rows.npy", mode="w+", dtype=np.float32, shape=(p.n_frames, p.width_px)
    )
    sink = _FrameSink(out, fmt, p)
    try:
        for i in progress_bar(range(p.n_frames), p.n_frames, progress, f"render {p.name}"):
            sink.write(i, scene.frame(i))
            rows[i] = scene.water_line_rows(i)
    finally:
        sink.close()
    rows.flush()
    del rows

    write_csv(truth / "intruder.csv", scene.truth_intruder())
    if scene.opaque_idx.size:
        # streamed block by block: 20,000 frames x hundreds of beads do not fit comfortably
        with atomic_write(truth / "beads.csv", "w", encoding="utf-8", newline="") as fh:
            for k, block in enumerate(scene.iter_truth_beads()):
                block.to_csv(fh, header=k == 0, index=False)
    write_csv(truth / "velocity_profile.csv", scene.truth_profile())
    _atomic_text(truth / "lines.json", json.dumps(_lines_json(scene), indent=1))
    par = p.to_dict()
    par.update(
        bed_row_px=p.bed_row_px,
        bottom_row_px=p.bottom_row_px,
        bottom_visible=p.bottom_visible,
        origin_row_px=p.origin_row_px,
        layers=p.layers,
        lambda_mm=p.lambda_mm,
        d_s_px=p.d_s_px,
        d_l_px=p.d_l_px,
        bead_interior_realised=scene.bead_levels[0],
        bead_rim_realised=scene.bead_levels[1],
        # the bed line by its definition (half the bulk solid fraction), beside bed_row_px (the
        # mean top of the packing, the origin of the velocity law)
        half_solid_fraction_row_px=scene.half_solid_fraction["row_px"],
        half_solid_fraction_h_b_mm=scene.half_solid_fraction["h_b_mm"],
        bulk_solid_fraction=scene.half_solid_fraction["bulk"],
        format=fmt,
    )
    if fmt == "avi":
        par["codec"] = sink.codec
    _atomic_text(truth / "params.json", json.dumps(par, indent=1))
    toml = out / "experiment.toml"
    _atomic_text(toml, experiment_toml(p, _SOURCES[fmt]))
    log.info("wrote %d frames of %s to %s", p.n_frames, p.name, out)
    return toml


def _lines_json(scene: Scene) -> dict:
    """Truth of the lines in the layout of the toolkit's ``lines.json`` (plus the waves)."""
    p = scene.params
    tl = scene.truth_lines()
    mean_rows = np.asarray(tl["water_rows_time_mean"])
    mpp = p.mm_per_px
    z = lambda row: float((p.origin_row_px - row) * mpp)  # noqa: E731
    return {
        "water_line": {
            "row_mean": tl["water_row_mean"],
            "row_std": float(np.std(mean_rows)),
            "rows": [round(float(v), 4) for v in mean_rows],
            "z_mm_mean": z(tl["water_row_mean"]),
            "rows_per_frame_file": "water_line_rows.npy",
        },
        "bed_line": {
            "row_mean": tl["bed_row"],
            "row_std": 0.0,
            "rows": [tl["bed_row"]] * int(p.width_px),
            "z_mm_mean": z(tl["bed_row"]),
            "half_solid_fraction_row": scene.half_solid_fraction["row_px"],
        },
        "h_w_mm": tl["h_w_mm"],
        "h_b_mm": tl["h_b_mm"],
        "bottom_row": tl["bottom_row"],
        "bottom_visible": tl["bottom_visible"],
        "z_origin": tl["z_origin"],
        "n_frames": int(p.n_frames),
        "waves": tl["waves"],
    }
