"""Benchmark of a long recording: every stage's rate, marginal and fixed costs, peak memory, and
the projected wall time of one hour of frames at 260 frames/s.

The 2,000 dense TIFF frames of ``bench_track.py`` (preset Sh2W2r2.5, 1024 x 500, rendered once
into the synthetic cache) are cycled from disk (frame i is file i mod 2,000, decoded every time)
into recordings of ``N / 2`` and ``N`` frames (default N = 20,000). Each length runs in a fresh
interpreter, so that its peak memory (``ru_maxrss``) is its own, through the stage entry points
with the settings of ``flume process``:

- lines: :func:`flume.lines.measure.measure_lines` (it samples ``[processing.lines] n_frames``
  frames spread over the recording);
- track: :func:`flume.tracking.tracks.measure_tracks`, intruder mode, every frame (at each
  cycle the intruder jumps back and is searched again: a few full-frame searches per cycle);
- velocity: :func:`flume.velocity.profile.measure_profile` (its planned pairs per gap);
- stats: :func:`flume.statistics.analysis.analyse_trajectory`.

The baseline, in the same interpreter: the fastest bare library loop over the same files
(``benchmarks/bare_read.py``). Printed per stage: seconds at both lengths, frames/s (frames the
stage reads), ratio to the bare read rate, the marginal cost per 1,000 frames
``(t(N) - t(N/2)) / (N/2) * 1000``, the fixed cost ``t(N/2) - N/2 * marginal``, peak memory at
both lengths, and the projection ``fixed + 936,000 * marginal`` for one hour at 260 frames/s. A
stage that reads a sample of the recording (lines: ``n_frames`` frames, velocity: ``pairs`` per
gap) costs at N what it costs for an hour once N is past its sample size: its projection is its
time at N. The machine may be shared: wall-clock numbers then carry the other load.

With ``--mode-all M``: ``--mode all`` streamed (detect, link frame by frame, tracks written in
chunks) on ``M / 2`` and ``M`` frames cycled from 12 rendered frames of the 2D bimodal preset,
peak memory of each (flat in the number of frames when the stream holds no table).

With ``--link-check K`` (default 2,000) the longer run's
streamed links of its first K frames are compared with linking them in memory.

Run: ``python benchmarks/bench_long.py [--frames 20000] [--mode-all 200] [--link-check K]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bare_read, bench_track

HOUR_FRAMES = 3600 * 260
PRESET = "Sh2W2r2.5"
SOURCE_FRAMES = 2000


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _experiment(p, folder: Path):
    import tomllib

    from data_synthetic.writer import experiment_toml
    from flume.config import experiment_from_dict

    return experiment_from_dict(tomllib.loads(experiment_toml(p, str(folder))))


def run_stages(n_frames: int) -> dict:
    """Every stage on ``n_frames`` cycled frames, in this interpreter."""
    from bare_read import bare_read, fastest
    from bench_track import ensure_recording

    from data_synthetic import preset
    from flume.io import FrameSequence, Recording
    from flume.lines.measure import measure_lines
    from flume.lines_json import Lines
    from flume.statistics.analysis import analyse_trajectory
    from flume.tracking.tracks import measure_tracks
    from flume.velocity.profile import measure_profile

    folder, _, _ = ensure_recording(PRESET, SOURCE_FRAMES)
    files = sorted(folder.glob("*.tif"))
    exp = _experiment(preset(PRESET, n_frames=SOURCE_FRAMES, seed=0), folder)

    class Cycled(FrameSequence):
        """The files decoded again at every cycle: the read cost of a long recording."""

        kind = "images"

        def __init__(self, rec: Recording, n: int) -> None:
            self.rec, self._n = rec, n
            self.roi, self.roi_offset = rec.roi, rec.roi_offset
            self.frame_shape, self.source = rec.frame_shape, f"{rec.source} (cycled)"

        def __len__(self) -> int:
            return self._n

        def _read_frame(self, index: int):
            return self.rec.read(int(index) % len(self.rec))

    base = Recording(folder)
    rec = Cycled(base, n_frames)
    for _ in base.iter_frames():  # page cache warm
        pass
    rates = bare_read(files[: min(n_frames, SOURCE_FRAMES)])
    bare_name, bare_fps = fastest(rates)
    out: dict = {"frames": n_frames, "bare_fps": bare_fps, "bare_loop": bare_name, "stages": {}}

    def stage(name: str, frames_read: int, fn):
        t0 = time.perf_counter()
        res = fn()
        dt = time.perf_counter() - t0
        out["stages"][name] = {"s": dt, "frames_read": frames_read, "peak_mb": _peak_mb()}
        return res

    settings = exp.processing
    n_lines = min(n_frames, settings.lines.n_frames)
    lm = stage("lines", n_lines, lambda: measure_lines(rec, exp, progress=False))
    bed_row = lm.lines["bed_line"]["row_mean"]
    tr = stage(
        "track",
        n_frames,
        lambda: measure_tracks(rec, exp, bed_row_px=bed_row, mode="intruder", progress=False),
    )
    pm = stage("velocity", 0, lambda: measure_profile(exp, rec, bed_row_px=bed_row, progress=False))
    # the velocity stage reads pairs of frames: its count is the pairs it measured
    out["stages"]["velocity"]["frames_read"] = int(sum(pm.accumulation.n_pairs.values()))
    stage(
        "stats",
        0,
        lambda: analyse_trajectory(
            tr.intruder,
            Lines.from_dict(lm.lines),
            {"velocity_fit": pm.fit.to_dict(), "inertial_band": pm.inertial_band},
            exp,
            profile=pm.derived,
            first_frame=0,
            last_frame=n_frames - 1,
        ),
    )
    out["peak_mb"] = _peak_mb()
    out["searches"] = tr.options.get("searches")
    # stages that read a sample of the recording: constant beyond their sample size
    out["caps"] = {"lines": settings.lines.n_frames, "velocity": settings.velocity.pairs or 0}
    return out


def run_mode_all(n_frames: int, link_check: int = 0) -> dict:
    """``--mode all`` streamed on ``n_frames`` frames cycled from 12 rendered bimodal2d frames,
    through the track stage's path (:func:`flume.tracking.tracks.measure_tracks` writing into a
    :class:`flume.rundir.TableWriter`, as ``flume track --mode all`` does). With ``link_check``
    > 0, the links of the first ``link_check`` frames are compared with in-memory linking."""
    import tempfile

    import data_synthetic
    from flume.io import ArrayRecording
    from flume.rundir import TableWriter
    from flume.tracking.tracks import measure_tracks

    p = data_synthetic.preset("bimodal2d", n_frames=12, seed=0)
    scene = data_synthetic.Scene(p)
    distinct = [scene.frame(i) for i in range(12)]
    rec = ArrayRecording(lambda i: distinct[i % 12], n_frames)
    with tempfile.TemporaryDirectory() as tmp:
        exp = _experiment(p, Path(tmp))
        t0 = time.perf_counter()
        w = TableWriter(Path(tmp) / "tracks.csv")
        res = measure_tracks(rec, exp, bed_row_px=None, mode="all", tracks_writer=w)
        w.close(columns=list(res.tracks.columns))
        dt = time.perf_counter() - t0
        peak = _peak_mb()  # before the check below, which holds the whole table
        same = _same_links_in_memory(Path(tmp) / "tracks.csv", exp, link_check)
    return {
        "frames": n_frames,
        "rows": w.rows,
        "tracks": res.summary["n_tracks"],
        "s": dt,
        "fps": n_frames / dt,
        "peak_mb": peak,
        **same,
    }


def _same_links_in_memory(path: Path, exp, n_check: int) -> dict:
    """Link the detections of the first ``n_check`` frames of a streamed ``tracks.csv`` again
    in memory (:func:`flume.tracking.linking.link_detections`, the whole table at once, the
    settings of :func:`~flume.tracking.tracks.measure_tracks`) and compare the track ids row
    by row: the streamed linking must be the in-memory linking."""
    import pandas as pd

    from flume.tracking.linking import link_detections, search_range_for

    if n_check <= 0:
        return {}
    streamed = pd.read_csv(path)
    streamed = streamed[streamed["frame"] < n_check].reset_index(drop=True)
    settings = exp.processing.track
    search_px = search_range_for(
        fps=exp.recording.fps,
        mm_per_px=exp.recording.mm_per_px,
        every=1,
        d_s_mm=exp.grains.d_s_mm,
        max_speed_m_s=settings.max_speed_m_s,
    )
    again = link_detections(
        streamed.drop(columns="particle"),
        search_range_px=search_px,
        memory=settings.memory,
        predict=search_px > 0.5 * exp.d_l_px,
    )
    key = ["frame", "x_px", "y_px"]
    a = streamed.sort_values(key).reset_index(drop=True)
    b = again.sort_values(key).reset_index(drop=True)
    differ = int((a["particle"].to_numpy() != b["particle"].to_numpy()).sum())
    return {"link_check_frames": n_check, "link_check_rows": len(a), "links_differ": differ}


def _child(kind: str, n: int, link_check: int = 0) -> dict:
    res = subprocess.run(
        [sys.executable, __file__, "--child", kind, str(n), "--link-check", str(link_check)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def report(short: dict, long: dict) -> list[str]:
    """The table of the two lengths, marginal and fixed costs, and the one-hour projection."""
    n1, n2 = short["frames"], long["frames"]
    bare = long["bare_fps"]
    lines = [
        f"frames: {n1} and {n2} (cycled from {SOURCE_FRAMES} dense TIFF files, {PRESET}); "
        f"bare read ({long['bare_loop']}): {bare:.0f} frames/s",
        "",
        "| stage | s at N/2 | s at N | frames (velocity: pairs) read at N | per s | / bare read | "
        "marginal s per 1,000 frames | fixed s | projected s, 1 h at 260 fps | "
        "projected s at the whole-run rate |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    total_fixed = total_marg = total_rate = 0.0
    noisy = []
    caps = long.get("caps", {})
    for name, s2 in long["stages"].items():
        s1 = short["stages"][name]
        if caps.get(name) and n2 >= caps[name]:
            # a sampled stage (lines: n_frames frames, velocity: pairs per gap) reads as much
            # at N as at any longer length: its cost at N is its cost for an hour
            marg, fixed = 0.0, s2["s"]
            by_rate = s2["s"]
        else:
            if s2["s"] < s1["s"]:
                noisy.append(name)  # the other load changed between the two runs
            marg = max(0.0, (s2["s"] - s1["s"]) / (n2 - n1))  # s per frame of the recording
            fixed = max(0.0, s1["s"] - n1 * marg)
            # the upper bound: every second of the run at N in proportion to the frames
            by_rate = s2["s"] * HOUR_FRAMES / n2
        total_rate += by_rate
        proj = fixed + HOUR_FRAMES * marg
        total_fixed += fixed
        total_marg += marg
        rate = s2["frames_read"] / s2["s"] if s2["frames_read"] else float("nan")
        lines.append(
            f"| {name} | {s1['s']:.1f} | {s2['s']:.1f} | {s2['frames_read']} | "
            f"{rate:.0f} | {rate / bare:.2f} | {1e3 * marg:.3f} | {fixed:.1f} | {proj:.0f} | "
            f"{by_rate:.0f} |"
        )
    proj = total_fixed + HOUR_FRAMES * total_marg
    lines += [
        "",
        f"peak memory: {short['peak_mb']:.0f} MB at {n1} frames, {long['peak_mb']:.0f} MB at "
        f"{n2} frames",
        f"one hour at 260 frames/s ({HOUR_FRAMES:,} frames): {proj / 60:.1f} min of stages "
        f"({total_fixed:.0f} s fixed + {HOUR_FRAMES * total_marg:.0f} s in proportion to the "
        f"frames); {total_rate / 60:.1f} min with every growing stage at its whole-run rate at "
        f"N (the upper bound); reading the frames alone at the bare rate: "
        f"{HOUR_FRAMES / bare / 60:.1f} min",
        *(
            [f"noisy: {', '.join(noisy)} took less time at N than at N/2 (other load)"]
            if noisy
            else []
        ),
        f"intruder searches at N (fast/window/full): {long.get('searches')}",
    ]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--mode-all", type=int, default=0, metavar="M")
    ap.add_argument("--no-stages", action="store_true", help="only the --mode-all part")
    ap.add_argument("--save", help="write the measurements of both lengths to this JSON file")
    ap.add_argument("--load", help="print the report of a --save file (nothing is run)")
    ap.add_argument(
        "--link-check",
        type=int,
        default=2000,
        metavar="K",
        help="--mode-all: compare the streamed links of the first K frames with in-memory "
        "linking (default 2,000; 0: no check)",
    )
    ap.add_argument("--child", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        kind, n = a.child[0], int(a.child[1])
        res = run_stages(n) if kind == "stages" else run_mode_all(n, a.link_check)
        print(json.dumps(res, default=float))
        return 0
    if a.load:
        short, long = json.loads(Path(a.load).read_text())
        print("\n".join(report(short, long)))
    elif not a.no_stages:
        short = _child("stages", a.frames // 2)
        long = _child("stages", a.frames)
        if a.save:
            Path(a.save).write_text(json.dumps([short, long], default=float))
        print("\n".join(report(short, long)))
    if a.mode_all:
        small = _child("all", a.mode_all // 2)
        big = _child("all", a.mode_all, a.link_check)
        print(
            f"--mode all streamed (bimodal2d, 12 distinct frames cycled): "
            f"{small['frames']} frames {small['fps']:.2f} frames/s, peak {small['peak_mb']:.0f} MB,"
            f" {small['rows']} rows; {big['frames']} frames {big['fps']:.2f} frames/s, peak "
            f"{big['peak_mb']:.0f} MB, {big['rows']} rows"
        )
        if "links_differ" in big:
            print(
                f"links of the first {big['link_check_frames']} frames "
                f"({big['link_check_rows']} rows) linked again in memory: "
                f"{big['links_differ']} rows with another track id"
            )
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
