"""Render a report.html in headless Chromium and save a screenshot to look at.

    python benchmarks/check_report_render.py RUN_OR_CAMPAIGN/report.html [--out shot.png]

Needs the Debian package ``chromium`` (``apt-get install -y chromium``). The page is loaded from
the file system with the network disabled, so a page that needs anything online shows it.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

# One lookup of the browser for the report check and the documentation check.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs"))
from check_site import find_chromium

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
]


def screenshot(
    html: Path, png: Path, *, width: int = 1200, height: int = 2400, timeout_s: float = 120.0
) -> Path:
    """Screenshot ``html`` into ``png`` with headless Chromium; raises if it fails."""
    if not html.is_file():
        raise FileNotFoundError(f"{html} does not exist")
    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium not installed (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            exe,
            *FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            f"--screenshot={png}",
            html.resolve().as_uri(),
        ]
        subprocess.run(cmd, check=True, capture_output=True, timeout=timeout_s)
    if not png.is_file():
        raise RuntimeError(f"chromium wrote no screenshot for {html}")
    return png


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("html", type=Path)
    ap.add_argument("--out", type=Path, default=Path("report_screenshot.png"))
    ap.add_argument("--height", type=int, default=2400)
    args = ap.parse_args()
    shot = screenshot(args.html, args.out, height=args.height)
    print(f"screenshot: {shot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
