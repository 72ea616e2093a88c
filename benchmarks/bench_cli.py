"""Start-up time of the command line: ``python -m flume --help`` against ``python -c "import numpy"``.

    python benchmarks/bench_cli.py [--repeat 7]

Runs both commands alternately in fresh interpreters, ``--repeat`` times each, from the root of
the checkout, and prints the median wall times and their ratio (the target is at most 3: the stage
table lives in light modules and no heavy library is imported before a stage runs). Also lists
the heavy libraries ``import flume.cli`` loads (none expected). On a shared machine single runs
vary by a factor 2; the median of alternating runs is the figure to quote.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "trackpy", "skimage", "scipy", "cv2", "pandas", "numpy")


def _wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each command (default 7)")
    args = ap.parse_args(argv)
    base = [sys.executable, "-c", "import numpy"]
    cli = [sys.executable, "-m", "flume", "--help"]
    _wall(base), _wall(cli)  # warm the file-system cache
    t_base, t_cli = [], []
    for _ in range(args.repeat):
        t_base.append(_wall(base))
        t_cli.append(_wall(cli))
    mb, mc = statistics.median(t_base), statistics.median(t_cli)
    code = f"import sys, flume.cli; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    loaded = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    print(f"python -c 'import numpy'  median {mb:.3f} s over {args.repeat} runs")
    print(f"python -m flume --help    median {mc:.3f} s over {args.repeat} runs")
    print(f"ratio flume --help / import numpy: {mc / mb:.2f} (target <= 3)")
    print(f"heavy libraries loaded by import flume.cli: {loaded or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
