"""Lazy access to the frames of a recording: image folders, globs, multi-page TIFF and video files.

A :class:`Recording` never loads the recording into memory: it knows how many frames there are and
reads one (or a chunk) on demand, cropped to the region of interest and converted to one grey type,
``uint8``. 16-bit frames are scaled by their bit depth (10, 12, 14 or 16 bits, read once per
recording from the first frame) so that a 12-bit camera does not come out dark.

Examples
--------
>>> rec = open_recording(exp)                              # doctest: +SKIP
>>> len(rec), rec[0].shape                                 # doctest: +SKIP
(20000, (500, 1024))
>>> for index, frame in rec.iter_frames(step=10): ...     # doctest: +SKIP
"""

from __future__ import annotations

import logging
import re
import threading
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import tifffile

__all__ = ["ArrayRecording", "FrameReadError", "FrameSequence", "Recording", "open_recording"]

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv")
_DIGITS = re.compile(r"(\d+)")


class FrameReadError(OSError):
    """A frame that is missing, unreadable or not of the recording's shape."""


def _natural_key(name: str) -> list:
    return [int(tok) if tok.isdigit() else tok.lower() for tok in _DIGITS.split(name)]


def _check_numbering(folder: Path, numbers: np.ndarray, pre: str, suf: str, width: int) -> None:
    """A frame missing from a regular numbering would shift t = index / fps of every later one."""
    step = np.diff(numbers)
    if step.size < 2 or (step == step.min()).all():
        return
    i = int(np.flatnonzero(step != step.min())[0])
    missing = int((numbers[-1] - numbers[0]) // step.min() + 1 - numbers.size)
    name = f"{pre}{numbers[i] + step.min():0{width}d}{suf}"
    raise FrameReadError(
        f"{folder / name} is missing: the frame numbers go from {numbers[i]} to {numbers[i + 1]} "
        f"({max(missing, 1)} frame(s) missing in all); every later frame would be timed "
        "wrongly (t = index / fps). Restore the frames, or cut the recording where they are"
    )


class _FileList(Sequence):
    """The frame files of a folder, stored compactly.

    Hours of recording are ~10^6 files; when every name is ``prefix + number + suffix`` (the usual
    camera output) only the numbers are kept, a few MB instead of ~100 MB of Python strings.
    """

    def __init__(self, folder: Path, names: list[str]):
        self.folder = folder
        names = sorted(names, key=_natural_key)
        self._names: list[str] | None = names
        self._numbers = None
        parts = [re.fullmatch(r"(.*?)(\d+)(\D*)", n) for n in names]
        if names and all(parts):
            pre, suf = parts[0].group(1), parts[0].group(3)
            widths = {len(p.group(2)) for p in parts}
            if all(p.group(1) == pre and p.group(3) == suf for p in parts) and len(widths) == 1:
                self._prefix, self._suffix, self._width = pre, suf, widths.pop()
                self._numbers = np.array([int(p.group(2)) for p in parts], dtype=np.int64)
                self._names = None
                _check_numbering(folder, self._numbers, pre, suf, self._width)

    def __len__(self) -> int:
        return len(self._numbers) if self._numbers is not None else len(self._names)

    def __getitem__(self, i):
        if self._numbers is not None:
            return self.folder / f"{self._prefix}{self._numbers[i]:0{self._width}d}{self._suffix}"
        return self.folder / self._names[i]


class FrameSequence:
    """Random and streamed access shared by every frame source: subclasses define ``__len__``,
    ``_read_frame(index)`` (an index already checked), ``source``, ``roi`` and ``roi_offset``.

    Bad frames: with the policy ``"fail"`` (default) an unreadable frame raises
    :class:`FrameReadError` when its turn comes. With ``"skip"`` (:meth:`set_bad_frames`) the
    streams (:meth:`iter_frames`, :meth:`read_or_skip`) leave it out, logging it once, and
    :attr:`bad_frames` lists it (index -> reason); once more than ``max_fraction`` of the
    recording's frames are bad, the run fails naming them (a camera that drops one frame in
    thousands is common, a recording that is mostly unreadable is not a recording).
    """

    kind = "frames"
    roi: tuple[int, int, int, int]
    roi_offset: tuple[int, int] = (0, 0)
    bad_frames_policy: str = "fail"
    max_bad_fraction: float = 0.01

    def set_bad_frames(self, policy: str, max_fraction: float = 0.01) -> FrameSequence:
        """Choose what an unreadable frame does: ``"fail"`` or ``"skip"`` (see the class).

        Parameters
        ----------
        policy : {"fail", "skip"}
            Raise at the first unreadable frame, or leave it out as a gap.
        max_fraction : float
            With ``"skip"``: the share of the frames [1] that may be bad (at least one frame).
        """
        if policy not in ("fail", "skip"):
            raise ValueError(f"bad_frames = {policy!r}; expected 'fail' or 'skip'")
        if not 0.0 <= max_fraction <= 1.0:
            raise ValueError(f"max_bad_fraction = {max_fraction!r}; expected a share in [0, 1]")
        self.bad_frames_policy = policy
        self.max_bad_fraction = float(max_fraction)
        return self

    @property
    def bad_frames(self) -> dict[int, str]:
        """Frames left out so far (index -> why), in the order met."""
        if "_bad" not in self.__dict__:
            self._bad: dict[int, str] = {}
        return self._bad

    def max_bad_frames(self) -> int:
        """How many bad frames the ``"skip"`` policy tolerates in this recording."""
        return max(1, int(self.max_bad_fraction * len(self)))

    def _bad_frame(self, index: int, exc: BaseException) -> None:
        """Frame ``index`` failed with ``exc``: raise it (policy ``"fail"``, or beyond the
        limit), else note it as a gap."""
        if self.bad_frames_policy != "skip" or not isinstance(exc, FrameReadError):
            raise exc
        if index not in self.bad_frames:
            self.bad_frames[index] = str(exc)
            log.warning("%s; left out as a gap (bad_frames = skip)", exc)
        if len(self.bad_frames) > self.max_bad_frames():
            listed = ", ".join(str(i) for i in sorted(self.bad_frames)[:20])
            more = "" if len(self.bad_frames) <= 20 else ", ..."
            raise FrameReadError(
                f"{getattr(self, 'source', 'recording')}: {len(self.bad_frames)} unreadable frames "
                f"({listed}{more}) out of {len(self)}; expected at most {self.max_bad_frames()} "
                f"(max_bad_fraction = {self.max_bad_fraction:g}). The recording is damaged "
                "beyond occasional dropped frames"
            ) from exc

    def read_or_skip(self, index: int) -> np.ndarray | None:
        """Frame ``index``, or None when it is unreadable and the policy is ``"skip"``."""
        try:
            return self.read(index)
        except FrameReadError as exc:
            self._bad_frame(int(index) % len(self), exc)
            return None

    def __len__(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def read(self, index: int) -> np.ndarray:
        """Frame ``index`` (negative counts from the end), cropped to the ROI.

        Raises
        ------
        IndexError
            For an index outside the recording, naming the source and the range.
        """
        index = int(index)
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"{self.source}: frame {index} out of range (0..{n - 1})")
        return self._read_frame(index)

    def _read_frame(self, index: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __getitem__(self, index: int) -> np.ndarray:
        return self.read(index)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of a cropped frame."""
        x0, y0, x1, y1 = self.roi
        return (y1 - y0, x1 - x0)

    # -- streaming ---------------------------------------------------------------------------------

    def indices(self, start: int = 0, stop: int | None = None, step: int = 1) -> range:
        """The frame indices ``start:stop:step`` clipped to the recording."""
        return range(*slice(start, stop, step).indices(self._n))

    def iter_frames(
        self,
        start: int = 0,
        stop: int | None = None,
        step: int = 1,
        *,
        prefetch: int = 4,
        batch: int = 8,
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(index, frame)`` for ``start:stop:step``, reading ahead in a background thread.

        Decoding (PNG, TIFF, video) releases the GIL, so reading the next frames while the caller
        processes the current one uses the second core; ``prefetch=0`` reads in the caller's thread.
        The thread reads ``batch`` frames per task: one hand-off between the threads per frame
        (a future, a wake-up, the GIL changing hands) costs about as much CPU as a fast per-frame
        step (``benchmarks/bench_track.py``). Memory stays bounded by ``prefetch`` frames plus
        two batches. A frame that cannot be read raises when its turn comes.
        """
        idx = self.indices(start, stop, step)
        if self.kind == "video":
            prefetch = 0  # one capture handle: sequential reads already stream
        if prefetch <= 0:
            for i in idx:
                frame = self.read_or_skip(i)
                if frame is not None:
                    yield i, frame
            return
        batch = max(1, int(batch))
        chunks = [idx[a : a + batch] for a in range(0, len(idx), batch)]
        ahead = max(1, -(-prefetch // batch))  # chunks in flight besides the one being used
        with ThreadPoolExecutor(max_workers=1) as pool:
            pending = deque(pool.submit(self._read_many, c) for c in chunks[: ahead + 1])
            nxt = ahead + 1
            while pending:
                frames = pending.popleft().result()
                if nxt < len(chunks):
                    pending.append(pool.submit(self._read_many, chunks[nxt]))
                    nxt += 1
                for i, frame in frames:
                    if isinstance(frame, BaseException):
                        self._bad_frame(i, frame)  # raises unless the frame is a gap to skip
                        continue
                    yield i, frame

    def _read_many(self, indices: range) -> list[tuple[int, np.ndarray | BaseException]]:
        """``(index, frame)`` of several frames, an exception in place of a frame that fails (the
        caller raises it in order, after the frames before it, or skips it by the policy)."""
        out: list[tuple[int, np.ndarray | BaseException]] = []
        for i in indices:
            try:
                out.append((i, self.read(i)))
            except Exception as exc:
                out.append((i, exc))
                if self.bad_frames_policy != "skip" or not isinstance(exc, FrameReadError):
                    break
        return out

    def iter_chunks(
        self, chunk_size: int = 64, start: int = 0, stop: int | None = None, step: int = 1
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield ``(indices, frames)`` with ``frames`` of shape (n, rows, columns), n <= chunk_size."""
        buf_idx, buf = [], []
        for i, frame in self.iter_frames(start, stop, step):
            buf_idx.append(i)
            buf.append(frame)
            if len(buf) == chunk_size:
                yield np.asarray(buf_idx), np.stack(buf)
                buf_idx, buf = [], []
        if buf:
            yield np.asarray(buf_idx), np.stack(buf)

    def close(self) -> None:
        """Release the source (nothing to release for frames in memory)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ArrayRecording(FrameSequence):
    """Frames held in memory or made on demand, with the interface of :class:`Recording`.

    For notebooks and tests that already have the frames (a stack, a list, or a function such as
    a synthetic scene's ``frame``) and want to run a stage on them without writing files.

    Parameters
    ----------
    frames : sequence of 2-D uint8 arrays, (n, rows, columns) array, or callable
        The frames, or ``frames(index) -> array`` (then ``n_frames`` is required).
    n_frames : int, optional
        Number of frames (default ``len(frames)``).
    name : str
        Used in error messages.
    """

    kind = "memory"

    def __init__(self, frames, n_frames: int | None = None, *, name: str = "<memory>"):
        self._get = frames if callable(frames) else frames.__getitem__
        if n_frames is None:
            if callable(frames):
                raise ValueError(f"{name}: n_frames is required when frames is a function")
            n_frames = len(frames)
        self._n = int(n_frames)
        if self._n < 1:
            raise ValueError(f"{name}: no frame (n_frames = {self._n}); expected at least 1")
        self.source = name
        first = np.asarray(self._get(0))
        if first.ndim != 2 or first.dtype != np.uint8:
            raise ValueError(
                f"{name}: frame 0 is {first.dtype} of shape {first.shape}; expected 2-D uint8"
            )
        self.frame_shape = first.shape
        self.roi = (0, 0, first.shape[1], first.shape[0])
        self.native_fps = None

    def __len__(self) -> int:
        return self._n

    def _read_frame(self, index: int) -> np.ndarray:
        return self._get(index)

    def __repr__(self) -> str:
        return f"ArrayRecording({self.source!r}, frames={self._n})"


class Recording(FrameSequence):
    """A recording opened for lazy, random and streamed frame access.

    Parameters
    ----------
    source : str or Path
        An image folder (PNG/TIFF/BMP/JPEG, natural sort of the names), a glob pattern
        (``frames/img_*.png``), a multi-page TIFF or a video file (mp4/avi/... through OpenCV).
    roi : sequence of 4 int, optional
        ``x0, y0, x1, y1`` [px] of the full frame (x1, y1 exclusive); frames are cropped to it.

    Attributes
    ----------
    kind : str
        ``"images"``, ``"tiff"`` or ``"video"``.
    frame_shape : tuple of int
        (rows, columns) of a full frame, before cropping.
    roi_offset : tuple of int
        (x0, y0): add it to coordinates measured in a cropped frame to get full-frame pixels.
    native_fps : float or None
        The frame rate stored in a video file (the experiment file's ``fps`` is the authority).

    Raises
    ------
    FileNotFoundError
        If the source does not exist or holds no frame.
    FrameReadError
        If the first frame cannot be read, or the ROI does not fit in it.
    """

    def __init__(self, source: str | Path, roi: Sequence[int] | None = None):
        self.source = Path(source).expanduser()
        self._lock = threading.Lock()
        self._cap = None
        self._cap_next = 0
        self.native_fps = None
        self._files: Sequence[Path] | None = None
        self._layout: _TiffLayout | None = None
        src = str(self.source)
        if any(ch in src for ch in "*?["):
            files = [p.name for p in self.source.parent.glob(self.source.name) if p.is_file()]
            self._init_files(self.source.parent, files, f"glob {src}")
        elif self.source.is_dir():
            files = [p.name for p in self.source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
            self._init_files(self.source, files, f"folder {src}")
        elif not self.source.exists():
            raise FileNotFoundError(f"recording source {src} does not exist")
        elif self.source.suffix.lower() in (".tif", ".tiff"):
            self.kind = "tiff"
            # tifffile reads the page offsets once and seeks each page directly; OpenCV's
            # imreadmulti walks the page chain from the start on every call (O(index) per frame).
            try:
                self._tif = tifffile.TiffFile(src)
                n = len(self._tif.pages)
            except (tifffile.TiffFileError, ValueError, OSError) as exc:
                raise FrameReadError(f"{src}: not a readable TIFF file ({exc})") from exc
            if n < 1:
                raise FrameReadError(f"{src}: the TIFF file holds no page")
            self._n = int(n)
        elif self.source.suffix.lower() in VIDEO_SUFFIXES:
            self.kind = "video"
            cap = cv2.VideoCapture(src)
            if not cap.isOpened():
                raise FrameReadError(f"{src}: OpenCV cannot open this video file")
            self._n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            fps = cap.get(cv2.CAP_PROP_FPS)
            self.native_fps = float(fps) if fps > 0 else None
            self._cap = cap
            if self._n < 1:
                raise FrameReadError(f"{src}: the video reports no frames")
        elif self.source.suffix.lower() in IMAGE_SUFFIXES:
            self._init_files(self.source.parent, [self.source.name], f"file {src}")
        else:
            raise FrameReadError(
                f"{src}: unknown recording type; expected an image folder, a glob, a multi-page TIFF "
                f"or a video ({', '.join(VIDEO_SUFFIXES)})"
            )
        first = self._read_raw(0)
        self.frame_shape = first.shape[:2]
        self._bit_shift = 0
        if first.dtype == np.uint16:
            bits = max(8, int(np.ceil(np.log2(int(first.max()) + 1))))
            bits = min(16, bits + (bits % 2))  # cameras write 10, 12, 14 or 16 bits
            self._bit_shift = bits - 8
        elif first.dtype != np.uint8:
            raise FrameReadError(f"{self._frame_name(0)}: unsupported pixel type {first.dtype}")
        self._dtype = first.dtype
        rows, cols = self.frame_shape
        if roi is None:
            roi = (0, 0, cols, rows)
        x0, y0, x1, y1 = (int(v) for v in roi)
        if not (0 <= x0 < x1 <= cols and 0 <= y0 < y1 <= rows):
            raise FrameReadError(
                f"{src}: ROI {list(roi)} [px] does not fit in the {cols}x{rows} frames; expected "
                f"0 <= x0 < x1 <= {cols} and 0 <= y0 < y1 <= {rows}"
            )
        self.roi = (x0, y0, x1, y1)
        self.roi_offset = (x0, y0)

    def _init_files(self, folder: Path, names: list[str], what: str) -> None:
        names = [n for n in names if Path(n).suffix.lower() in IMAGE_SUFFIXES]
        if not names:
            raise FileNotFoundError(
                f"{what} holds no image file ({', '.join(IMAGE_SUFFIXES)}); expected the frames of a "
                "recording"
            )
        self.kind = "images"
        self._files = _FileList(folder, names)
        self._n = len(self._files)
        first = self._files[0]
        # the layout of the first file, parsed once per recording (None: not a plain layout)
        self._layout = _TiffLayout.of(first) if first.suffix.lower() in (".tif", ".tiff") else None

    # -- basic access ------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self._n

    def _read_frame(self, index: int) -> np.ndarray:
        """Frame ``index`` (checked by :meth:`FrameSequence.read`), grey ``uint8``, cropped."""
        return self._convert(self._read_raw(index), index)

    def _frame_name(self, index: int) -> str:
        if self.kind == "images":
            return f"frame {index} ({self._files[index]})"
        return f"frame {index} of {self.source}"

    def _read_raw(self, index: int) -> np.ndarray:
        if self.kind == "images":
            path = self._files[index]
            if path.suffix.lower() in (".tif", ".tiff"):
                return self._read_tiff_file(path, index)
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if img is None:
                what = "is missing" if not path.exists() else "cannot be read as an image"
                raise FrameReadError(f"{self._frame_name(index)} {what}")
        elif self.kind == "tiff":
            img = self._read_tiff_page(index)
        else:
            img = self._read_video(index)
        return img

    def _read_tiff_page(self, index: int) -> np.ndarray:
        try:
            with self._lock:
                img = self._tif.pages[index].asarray()
        # a codec tifffile lacks (e.g. CCITT without imagecodecs): ask OpenCV
        except Exception as exc:
            ok, pages = cv2.imreadmulti(str(self.source), index, 1, flags=cv2.IMREAD_UNCHANGED)
            if not ok or not pages:
                raise FrameReadError(
                    f"{self._frame_name(index)} cannot be read (tifffile: {exc}; OpenCV neither)"
                ) from exc
            return pages[0]
        return _tifffile_as_cv(img)

    def _read_tiff_file(self, path: Path, index: int) -> np.ndarray:
        """One single-page TIFF file of a folder. tifffile decodes an uncompressed page about
        twice as fast as ``cv2.imread`` (``benchmarks/bench_track.py`` measures both), and
        its ``TiffFile(...).pages[0]`` skips the series analysis of ``tifffile.imread``."""
        try:
            if self._layout is not None:
                img = self._layout.read(path)
                if img is not None:
                    return img
            with tifffile.TiffFile(path) as tif:
                return _tifffile_as_cv(tif.pages[0].asarray())
        except FileNotFoundError:
            raise FrameReadError(f"{self._frame_name(index)} is missing") from None
        except Exception as exc:
            # a codec tifffile lacks (CCITT without imagecodecs, as in some camera files)
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise FrameReadError(
                    f"{self._frame_name(index)} cannot be read as an image (tifffile: {exc}; "
                    "OpenCV neither)"
                ) from exc
            return img

    def _read_video(self, index: int) -> np.ndarray:
        with self._lock:
            if index != self._cap_next:
                if 0 < index - self._cap_next <= 32:  # skipping by grab() is cheaper than seeking
                    while self._cap_next < index:
                        self._cap.grab()
                        self._cap_next += 1
                else:
                    self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, img = self._cap.read()
            self._cap_next = index + 1
        if not ok or img is None:
            raise FrameReadError(f"{self._frame_name(index)} cannot be decoded")
        return img

    def _convert(self, img: np.ndarray, index: int) -> np.ndarray:
        if img.ndim == 3:
            code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
            img = cv2.cvtColor(img, code)
        if img.shape[:2] != tuple(self.frame_shape):
            raise FrameReadError(
                f"{self._frame_name(index)} is {img.shape[1]}x{img.shape[0]} px; expected "
                f"{self.frame_shape[1]}x{self.frame_shape[0]} like the first frame"
            )
        if img.dtype != self._dtype:
            raise FrameReadError(
                f"{self._frame_name(index)} is {8 * img.dtype.itemsize}-bit; expected "
                f"{8 * self._dtype.itemsize}-bit like the first frame (mixed bit depths would be "
                "scaled differently)"
            )
        x0, y0, x1, y1 = self.roi
        img = img[y0:y1, x0:x1]
        if img.dtype == np.uint16:
            img = np.clip(img >> self._bit_shift, 0, 255).astype(np.uint8)
        elif img.dtype != np.uint8:
            raise FrameReadError(f"{self._frame_name(index)}: unsupported pixel type {img.dtype}")
        return np.ascontiguousarray(img)

    def close(self) -> None:
        if getattr(self, "_tif", None) is not None:
            self._tif.close()
            self._tif = None
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __repr__(self) -> str:
        return (
            f"Recording({str(self.source)!r}, kind={self.kind!r}, frames={self._n}, roi={self.roi})"
        )


class _TiffLayout:
    """The byte layout of an uncompressed single-page TIFF file, taken from the first file of a
    folder and reused for every file with the same header.

    Why by hand: tifffile parses the header and the tags of each file in Python (about 0.3 ms a
    file, holding the GIL the tracking thread needs), and no library reuses a parsed layout
    across files. A camera writes every frame of a recording with the same header, tags and
    pixel offset; a file of the same size whose bytes outside the pixel data equal the first
    file's has, byte for byte, the same layout, so its pixels are a view of the bytes read
    (one ``readinto``, which releases the GIL). Any other file (another size, a changed tag, a
    truncated file) goes through tifffile as before. The layout is taken only when decoding
    the first file this way gives exactly what tifffile gives (``tests/test_io.py``).
    """

    def __init__(self, size: int, offset: int, nbytes: int, head: bytes, tail: bytes, dtype, shape):
        self.size, self.offset, self.end = size, offset, offset + nbytes
        self.head, self.tail = head, tail
        self.dtype, self.shape = dtype, shape

    @classmethod
    def of(cls, path: Path) -> _TiffLayout | None:
        """The layout of ``path``, or None when it is not one plain uncompressed page (or cannot
        be read: the per-file path then reports the error)."""
        try:
            data = path.read_bytes()
            with tifffile.TiffFile(path) as tif:
                if len(tif.pages) != 1:
                    return None
                page = tif.pages[0]
                plain = (
                    page.compression == 1
                    and page.predictor == 1
                    and page.fillorder == 1
                    and not page.is_tiled
                    and (page.samplesperpixel == 1 or page.planarconfig == 1)
                    and page.bitspersample in (8, 16)
                    and page.dataoffsets
                )
                if not plain:
                    return None
                offsets = np.asarray(page.dataoffsets, dtype=np.int64)
                counts = np.asarray(page.databytecounts, dtype=np.int64)
                if not (offsets[1:] == offsets[:-1] + counts[:-1]).all():
                    return None  # strips not stored one after the other
                expected = page.asarray()
                dtype = np.dtype(page.dtype).newbyteorder(tif.byteorder)
        except Exception:  # a codec tifffile lacks, a damaged first file: no layout
            return None
        off, nbytes = int(offsets[0]), int(counts.sum())
        if nbytes != expected.nbytes or off + nbytes > len(data):
            return None
        layout = cls(
            len(data), off, nbytes, data[:off], data[off + nbytes :], dtype, expected.shape
        )
        got = layout.read(path)
        if got is None or got.dtype != expected.dtype or not np.array_equal(got, expected):
            return None
        return layout

    def read(self, path: Path) -> np.ndarray | None:
        """The pixels of ``path`` when it has this layout, else None. A missing file raises
        FileNotFoundError."""
        buf = np.empty(self.size + 1, dtype=np.uint8)  # one byte more: a longer file differs
        with open(path, "rb", buffering=0) as fh:
            n = fh.readinto(buf)
        if n != self.size:
            return None
        view = memoryview(buf)
        if view[: self.offset] != self.head or view[self.end : self.size] != self.tail:
            return None
        img = buf[self.offset : self.end].view(self.dtype).reshape(self.shape)
        # tifffile hands big-endian samples over in the machine's order: so does this
        return img if self.dtype.isnative else img.astype(self.dtype.newbyteorder("="))


def _tifffile_as_cv(img: np.ndarray) -> np.ndarray:
    """A page as tifffile gives it (RGB order, bilevel as bool) in OpenCV's conventions (BGR,
    uint8), so that the grey conversion is the same whichever library decoded the frame."""
    if img.ndim == 3 and img.shape[2] in (3, 4):
        return cv2.cvtColor(img, cv2.COLOR_RGBA2BGRA if img.shape[2] == 4 else cv2.COLOR_RGB2BGR)
    if img.dtype == bool:
        return img.astype(np.uint8) * 255
    return img


def open_recording(exp) -> Recording:
    """Open the frames of an :class:`~flume.config.Experiment`, cropped to its ROI, with its
    bad-frames policy (``[recording] bad_frames``, ``max_bad_fraction``)."""
    rec = Recording(exp.source_path, roi=exp.recording.roi)
    return rec.set_bad_frames(exp.recording.bad_frames, exp.recording.max_bad_fraction)
