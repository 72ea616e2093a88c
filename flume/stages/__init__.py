"""The processing stages, one module each, and their registry.

Every stage module defines the same interface (``docs/architecture.md``, "Stage modules"):

``NAME``
    The stage name, also its sub-command (``python -m flume NAME``).
``NEEDS``
    The stages whose outputs ``run()`` reads.
``OUTPUTS``
    The run-directory files whose presence means the stage is done.
``HELP``, ``DESCRIPTION``
    The one-line help and the paragraph of ``python -m flume NAME --help``.
``add_arguments(parser)``, ``options_from_args(args)``
    The stage's own command-line options, and the keyword arguments of ``run()`` they give.
``run(exp, run_dir, *, force=False, progress=True, **options) -> dict``
    Reads its inputs from the run directory (a missing one is a ``FileNotFoundError`` naming the
    file and the stage that writes it), writes its outputs and figures, returns a summary. It
    never runs another stage: :mod:`flume.pipeline` runs the prerequisites.
``console_summary(result, run_dir) -> str``
    What the command line prints after ``run()``.

A stage whose needs depend on its options also defines ``needs(options) -> tuple[str, ...]``
(``numbers`` reads no ``lines.json`` when the water depth is given).

The stage modules are the stage table of the command line: their module-level imports are light,
and ``run()`` imports its subject's entry point (``measure_*``), the frame reader and its figures
when the stage runs, so ``python -m flume --help`` starts at once.
"""

from __future__ import annotations

from types import ModuleType

from flume.stages import lines, numbers, stats, track, velocity

__all__ = ["STAGES", "needs_of"]

#: every stage by name, in processing order (each after the stages it needs)
STAGES: dict[str, ModuleType] = {m.NAME: m for m in (lines, track, velocity, numbers, stats)}


def needs_of(name: str, options: dict | None = None) -> tuple[str, ...]:
    """The stages the stage ``name`` reads the outputs of, with these ``run()`` options."""
    stage = STAGES[name]
    if options is not None and hasattr(stage, "needs"):
        return tuple(stage.needs(options))
    return tuple(stage.NEEDS)
