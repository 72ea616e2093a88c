"""Progress of long steps, suited to where the output goes.

On a terminal, a tqdm bar (redrawn at most once a second). Anywhere else (a batch job's log,
``nohup``, CI) a redrawn bar is hundreds of lines of carriage returns, so the step logs one line
per 10 % instead, with its rate and the time left::

    INFO flume.progress: track: 40 % (800/2000 frames), 1,130 frames/s, 0:00:01 left

Only a long step (projected to last :data:`LONG_STEP_S` or more) logs its 10 % marks; a shorter
one logs its last line only, so a whole ``flume process`` or ``flume demo`` logs a few dozen
lines at most. The lines go to the logger
``flume.progress`` at INFO; :func:`show_progress_lines` lets them through when the rest of the
log is at WARNING (the command line's default), and ``-q`` leaves them out with the bars.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterable, Iterator
from datetime import timedelta
from typing import Any, TextIO

__all__ = ["LogProgress", "on_terminal", "progress_bar", "show_progress_lines"]

log = logging.getLogger("flume.progress")

#: a step that ends within this time [s] logs no intermediate line (only its final one)
QUIET_FOR_S = 2.0
#: a step projected (from its rate so far) to last less than this [s] logs only its final line
LONG_STEP_S = 60.0


def on_terminal(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (default ``sys.stderr``, where tqdm draws) is an interactive terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or replaced by an object without isatty
        return False


def show_progress_lines(enabled: bool = True) -> None:
    """Let the progress lines through (INFO on ``flume.progress``) whatever the root level,
    or silence them (``enabled=False``, for ``-q``)."""
    log.setLevel(logging.INFO if enabled else logging.CRITICAL)


class LogProgress:
    """A tqdm-like progress counter that logs one line per ``every`` (a share of ``total``).

    Parameters
    ----------
    iterable : iterable, optional
        Wrapped: iterating the object iterates it and counts one per item.
    total : int
        Items of the step.
    desc : str
        Name of the step in the lines.
    unit : str
        What is counted (``frame``, ``pair``).
    every : float
        Share of ``total`` between two lines [1].
    """

    def __init__(
        self,
        iterable: Iterable | None = None,
        *,
        total: int,
        desc: str,
        unit: str = "frame",
        every: float = 0.1,
    ) -> None:
        self.iterable = iterable
        self.total = max(int(total), 0)
        self.desc = desc
        self.unit = unit
        self.n = 0
        self._step = max(1, round(every * self.total)) if self.total else 1
        self._next = self._step
        # the marks 10 %, 20 %, ... 90 %: a 100 % mark short of the total (rounded steps) is not
        # one, the final line says it
        self._marks = max(1, round(1.0 / every)) - 1
        self._t0 = time.perf_counter()
        self._closed = False
        self.lines = 0  # lines logged (for tests)

    def __iter__(self) -> Iterator:
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items; log a line each time a 10 % mark is passed."""
        self.n += n
        if self.n >= self._next and self.n < self.total and self.n // self._step <= self._marks:
            self._next = (self.n // self._step + 1) * self._step
            elapsed = time.perf_counter() - self._t0
            if elapsed >= QUIET_FOR_S and elapsed * self.total / self.n >= LONG_STEP_S:
                self._emit()

    def _emit(self) -> None:
        elapsed = time.perf_counter() - self._t0
        rate = self.n / elapsed if elapsed > 0 else float("nan")
        left = (self.total - self.n) / rate if rate > 0 else float("nan")
        pct = 100 * self.n / self.total if self.total else 100.0
        when = (
            f"{timedelta(seconds=round(left))} left"
            if self.n < self.total and left == left
            else f"done in {timedelta(seconds=round(elapsed))}"
        )
        log.info(
            "%s: %.0f %% (%d/%d %ss), %s %ss/s, %s",
            self.desc,
            pct,
            self.n,
            self.total,
            self.unit,
            f"{rate:,.0f}" if rate == rate else "?",
            self.unit,
            when,
        )
        self.lines += 1

    def close(self) -> None:
        """The final line (once)."""
        if not self._closed:
            self._closed = True
            if self.n:
                self._emit()

    def __enter__(self) -> LogProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class _NoProgress:
    """Progress disabled: the iterable itself, and an ``update`` that does nothing."""

    def __init__(self, iterable: Iterable | None) -> None:
        self.iterable = iterable

    def __iter__(self) -> Iterator:
        return iter(self.iterable)

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def progress_bar(
    iterable: Iterable | None = None,
    total: int | None = None,
    enabled: bool = True,
    desc: str = "",
    *,
    unit: str = "frame",
    terminal: bool | None = None,
):
    """``iterable`` (or a counter of ``total`` items, with ``update``) shown as progress.

    Parameters
    ----------
    iterable : iterable, optional
        What the step iterates over.
    total : int, optional
        Its length (default ``len(iterable)``).
    enabled : bool
        False: no output at all (``--no-progress``, ``-q``).
    desc, unit : str
        Step name and counted unit.
    terminal : bool, optional
        Force the terminal (tqdm) or the log form (default: :func:`on_terminal`).

    Returns
    -------
    tqdm, LogProgress or a pass-through
        Iterate it (with ``iterable``) or call ``update(n)``; ``close()`` ends it.
    """
    if total is None:
        total = len(iterable)  # type: ignore[arg-type]
    if not enabled:
        return _NoProgress(iterable)
    if on_terminal() if terminal is None else terminal:
        from tqdm.auto import tqdm  # lazy: tqdm's import costs ~0.1 s, only with a bar

        return tqdm(iterable, total=total, desc=desc, unit=unit, mininterval=1.0)
    return LogProgress(iterable, total=total, desc=desc, unit=unit)
