"""Check the built documentation site: links, images, gallery, API entries, and a browser's view.

    python docs/check_site.py docs/_build/html [--no-browser] [--max-example-s 30]

Checks, each printing what it found (exit status 1 if anything is wrong):

- **internal links**: every ``href`` and ``src`` of every page that points inside the site resolves
  to a file, and its ``#fragment`` to an ``id`` on the target page; every cross-reference of the
  written pages (guide, gallery) found its target; nothing is loaded from the network (no
  ``http(s)://`` script, style sheet, image or frame);
- **gallery**: every example page shows at least one figure, and ran in under
  ``--max-example-s`` seconds (the running time sphinx-gallery states on the page);
- **API**: every name of every public ``__all__`` of ``flume``, ``model`` and ``data_synthetic``
  is in the site's ``objects.inv`` (so its docstring was rendered);
- **browser**: the index, the first gallery example and the ``flume`` API page open in headless
  Chromium with no console error, no failed request, no request to the network, and no broken
  image (skipped when Chromium is not installed, or with ``--no-browser``).

The browser is driven through the Chrome DevTools protocol with a small WebSocket client from the
standard library, so the check needs nothing beyond Chromium itself.
"""

from __future__ import annotations

import argparse
import base64
import html.parser
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent

EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)  # http:, https:, mailto:, data:, ...


# ------------------------------------------------------------------------------------------------
# Static checks of the HTML files
# ------------------------------------------------------------------------------------------------


@dataclass
class Page:
    """The links, resources and ids of one HTML page."""

    links: list[tuple[str, str]] = field(default_factory=list)  # (tag, url)
    resources: list[tuple[str, str]] = field(default_factory=list)  # loaded by the browser
    ids: set[str] = field(default_factory=set)
    images: list[str] = field(default_factory=list)
    unresolved: list[str] = field(default_factory=list)  # cross-references Sphinx left as text


class _Parser(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.page = Page()
        self.in_link = 0
        self.xref: list[str] | None = None  # text of an unresolved cross-reference being read

    def handle_endtag(self, tag: str) -> None:
        if tag == "a":
            self.in_link = max(0, self.in_link - 1)
        if tag == "code" and self.xref is not None:
            self.page.unresolved.append("".join(self.xref))
            self.xref = None

    def handle_data(self, data: str) -> None:
        if self.xref is not None:
            self.xref.append(data)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v for k, v in attrs if v is not None}
        if tag == "a" and "href" in a:
            self.in_link += 1
        if tag == "code" and "xref" in a.get("class", "").split() and not self.in_link:
            self.xref = []
        for key in ("id", "name"):
            if key in a and (key == "id" or tag == "a"):
                self.page.ids.add(a[key])
        if "href" in a:
            self.page.links.append((tag, a["href"]))
            if tag == "link" and a.get("rel", "") in ("stylesheet", "preload", "icon"):
                self.page.resources.append((tag, a["href"]))
        if "src" in a and tag in ("img", "script", "iframe", "source", "video", "audio"):
            self.page.links.append((tag, a["src"]))
            self.page.resources.append((tag, a["src"]))
            if tag == "img":
                self.page.images.append(a["src"])


def parse_page(path: Path) -> Page:
    p = _Parser()
    p.feed(path.read_text(encoding="utf-8", errors="replace"))
    return p.page


def check_links(site: Path) -> list[str]:
    """Broken internal links and images, missing anchors, and resources loaded from the network."""
    problems: list[str] = []
    # _static/ holds the theme's template fragments (not pages): left out.
    pages = {p: parse_page(p) for p in sorted(site.rglob("*.html")) if "_static" not in p.parts}
    for path, page in pages.items():
        rel = path.relative_to(site)
        if rel.parts[0] != "api":  # the API pages name types that are not documented
            problems += [f"{rel}: unresolved reference {x}" for x in page.unresolved]
        for tag, url in page.resources:
            if url.startswith(("http://", "https://", "//")):
                problems.append(f"{rel}: <{tag}> loads {url} from the network")
        for tag, url in page.links:
            if not url or EXTERNAL.match(url) or url.startswith("//"):
                continue
            parsed = urllib.parse.urlsplit(url)
            target = path if not parsed.path else (path.parent / urllib.parse.unquote(parsed.path))
            target = Path(os.path.normpath(target))
            if not parsed.path and not parsed.fragment:
                continue
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                problems.append(
                    f"{rel}: <{tag}> {url} -> {os.path.relpath(target, site)} does not exist"
                )
                continue
            frag = urllib.parse.unquote(parsed.fragment)
            if frag and target.suffix == ".html":
                ids = pages[target].ids if target in pages else parse_page(target).ids
                if frag not in ids:
                    problems.append(f"{rel}: <{tag}> {url}: no id {frag!r} in {target.name}")
    return problems


def check_gallery(site: Path, max_example_s: float) -> tuple[list[str], dict[str, float]]:
    """Every example page has a figure; every example ran under ``max_example_s`` seconds."""
    problems: list[str] = []
    examples = sorted((site / "auto_examples").glob("plot_*.html"))
    if not examples:
        problems.append("auto_examples/: no gallery example page")
    for page in examples:
        figs = [s for s in parse_page(page).images if "sphx_glr_" in s and "thumb" not in s]
        if not figs:
            problems.append(f"auto_examples/{page.name}: no figure")
        for src in figs:
            if not (page.parent / src).is_file():
                problems.append(f"auto_examples/{page.name}: figure {src} missing")
    times: dict[str, float] = {}
    for page in examples:
        # sphinx-gallery writes "Total running time of the script: (M minutes S seconds)"
        text = re.sub(r"<[^>]+>", " ", page.read_text(encoding="utf-8"))
        m = re.search(r"running time of the script:\s*\(\s*(\d+) minutes\s*([\d.]+) seconds", text)
        if not m:
            problems.append(f"auto_examples/{page.name}: no running time (did it run?)")
            continue
        times[page.stem] = int(m.group(1)) * 60 + float(m.group(2))
        if times[page.stem] > max_example_s:
            problems.append(f"{page.stem} ran {times[page.stem]:.1f} s (limit {max_example_s:g} s)")
    return problems, times


def check_api(site: Path) -> tuple[list[str], int]:
    """Every public ``__all__`` name is an entry of the site's inventory (objects.inv)."""
    from sphinx.util.inventory import InventoryFile

    sys.path[:0] = [str(ROOT), str(DOCS / "_ext")]
    import apipages

    with open(site / "objects.inv", "rb") as fh:
        inv = InventoryFile.load(fh, "", posixpath_join)
    entries: set[str] = set()
    data = inv.data if hasattr(inv, "data") else inv
    for kind, objs in data.items():
        if kind.startswith("py:"):
            entries.update(objs)
    modules = apipages.public_modules()
    home = apipages.home_of(modules)
    problems = []
    n = 0
    for mod_name, mod in modules.items():
        if mod_name not in entries:
            problems.append(f"module {mod_name} has no API entry")
        for name in apipages.exported(mod):
            n += 1
            obj = getattr(mod, name)
            full = (
                obj.__name__ if isinstance(obj, type(sys)) else f"{home[(mod_name, name)]}.{name}"
            )
            if full not in entries:
                problems.append(f"{mod_name}.{name} (documented as {full}) is not in objects.inv")
    return problems, n


def posixpath_join(a: str, b: str) -> str:
    return f"{a}/{b}" if a else b


# ------------------------------------------------------------------------------------------------
# Headless Chromium through the DevTools protocol
# ------------------------------------------------------------------------------------------------


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class WebSocket:
    """The client side of RFC 6455, text frames only: enough for the DevTools protocol."""

    def __init__(self, url: str, timeout_s: float = 30.0) -> None:
        u = urllib.parse.urlsplit(url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError(f"{url}: connection closed during the handshake")
            head += chunk
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status + b" ":
            raise ConnectionError(f"{url}: handshake refused ({status.decode(errors='replace')})")
        self.buffer = head.split(b"\r\n\r\n", 1)[1]

    def send(self, text: str) -> None:
        data = text.encode()
        n = len(data)
        header = bytes([0x81])
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack("!H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack("!Q", n)
        mask = os.urandom(4)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _read(self, n: int) -> bytes:
        while len(self.buffer) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("DevTools connection closed")
            self.buffer += chunk
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        return out

    def recv(self) -> str:
        parts = []
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack("!H", self._read(2))
            elif n == 127:
                (n,) = struct.unpack("!Q", self._read(8))
            payload = self._read(n)
            opcode = b0 & 0x0F
            if opcode == 0x8:
                raise ConnectionError("DevTools connection closed by the browser")
            if opcode in (0x9, 0xA):  # ping / pong: not used by Chromium here
                continue
            parts.append(payload)
            if b0 & 0x80:
                return b"".join(parts).decode(errors="replace")

    def close(self) -> None:
        self.sock.close()


class Browser:
    """Headless Chromium with one page, driven over the DevTools protocol."""

    def __init__(self, timeout_s: float = 60.0) -> None:
        exe = find_chromium()
        if exe is None:
            raise FileNotFoundError("chromium not installed (apt-get install -y chromium)")
        self.timeout_s = timeout_s
        self.profile = tempfile.TemporaryDirectory()
        self.proc = subprocess.Popen(
            [
                exe,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                f"--user-data-dir={self.profile.name}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        port = None
        deadline = time.monotonic() + timeout_s
        while port is None and time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line and self.proc.poll() is not None:
                break
            m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if m:
                port = int(m.group(1))
        if port is None:
            self.close()
            raise RuntimeError("chromium did not start its DevTools server")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            targets = json.load(r)
        page = next(t for t in targets if t.get("type") == "page")
        self.ws = WebSocket(page["webSocketDebuggerUrl"], timeout_s)
        self.next_id = 0
        for method in ("Page.enable", "Runtime.enable", "Log.enable", "Network.enable"):
            self.call(method)

    def call(self, method: str, params: dict | None = None, events: list | None = None) -> dict:
        """Send one command and wait for its answer; events received meanwhile go to ``events``."""
        self.next_id += 1
        msg_id = self.next_id
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params or {}}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if events is not None and "method" in msg:
                events.append(msg)

    def open(self, url: str, settle_s: float = 1.0) -> list[dict]:
        """Load ``url`` and return the events until ``settle_s`` after its load event."""
        events: list[dict] = []
        self.call("Page.navigate", {"url": url}, events)
        deadline = time.monotonic() + self.timeout_s
        loaded_at = None
        self.ws.sock.settimeout(0.2)
        try:
            while time.monotonic() < deadline:
                if any(e["method"] == "Page.loadEventFired" for e in events) and loaded_at is None:
                    loaded_at = time.monotonic()
                if loaded_at is not None and time.monotonic() - loaded_at > settle_s:
                    break
                try:
                    msg = json.loads(self.ws.recv())
                except TimeoutError:
                    continue
                if "method" in msg:
                    events.append(msg)
        finally:
            self.ws.sock.settimeout(self.timeout_s)
        if loaded_at is None:
            raise RuntimeError(f"{url}: no load event within {self.timeout_s:g} s")
        return events

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        return res.get("result", {}).get("value")

    def close(self) -> None:
        if getattr(self, "ws", None) is not None:
            self.ws.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.profile.cleanup()


#: every image that finished loading without pixels, by its source
BROKEN_IMAGES_JS = (
    "JSON.stringify(Array.from(document.images)"
    ".filter(i => i.complete && i.naturalWidth === 0).map(i => i.getAttribute('src')))"
)


def page_problems(browser: Browser, path: Path) -> list[str]:
    """Console errors, exceptions, failed or network requests and broken images of one page."""
    url = path.resolve().as_uri()
    events = browser.open(url)
    out = []
    for e in events:
        m, p = e["method"], e.get("params", {})
        if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            out.append(f"console error: {text}")
        elif m == "Runtime.exceptionThrown":
            out.append(f"exception: {p['exceptionDetails'].get('text')}")
        elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
            out.append(f"log error: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        elif m == "Network.requestWillBeSent":
            req = p["request"]["url"]
            if req.startswith(("http://", "https://")):
                out.append(f"network request: {req}")
        elif m == "Network.loadingFailed" and not p.get("canceled"):
            out.append(f"failed request: {p.get('errorText')} ({p.get('type')})")
    broken = json.loads(browser.evaluate(BROKEN_IMAGES_JS) or "[]")
    out += [f"broken image: {src}" for src in broken]
    return [f"{path.name}: {msg}" for msg in out]


def browser_pages(site: Path) -> list[Path]:
    """The pages the browser check opens: the index, one gallery example, one API page."""
    examples = sorted((site / "auto_examples").glob("plot_*.html"))
    pages = [site / "index.html"]
    if examples:
        pages.append(examples[0])
    pages.append(site / "api" / "flume.html")
    return pages


def check_browser(pages: list[Path]) -> list[str]:
    browser = Browser()
    try:
        problems = []
        for page in pages:
            if not page.is_file():
                problems.append(f"{page}: missing")
                continue
            problems += page_problems(browser, page)
        return problems
    finally:
        browser.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("site", type=Path, help="the built HTML folder, e.g. docs/_build/html")
    ap.add_argument("--no-browser", action="store_true", help="skip the Chromium check")
    ap.add_argument(
        "--max-example-s",
        type=float,
        default=30.0,
        help="largest run time of one gallery example [s] (default 30)",
    )
    args = ap.parse_args(argv)
    site = args.site.resolve()
    if not (site / "index.html").is_file():
        print(f"error: {site} holds no index.html; build the site first", file=sys.stderr)
        return 2
    problems: list[str] = []
    links = check_links(site)
    n_pages = len(list(site.rglob("*.html")))
    print(f"internal links: {n_pages} pages, {len(links)} problem(s)")
    gallery, times = check_gallery(site, args.max_example_s)
    if times:
        print(
            f"gallery: {len(times)} examples, {sum(times.values()):.1f} s in all, slowest "
            f"{max(times, key=times.get)} {max(times.values()):.1f} s"
        )
    api, n_names = check_api(site)
    print(f"API: {n_names} names of __all__ lists, {len(api)} missing from objects.inv")
    problems += links + gallery + api
    if args.no_browser:
        print("browser: skipped (--no-browser)")
    elif find_chromium() is None:
        print("browser: skipped (chromium not installed)")
    else:
        pages = browser_pages(site)
        found = check_browser(pages)
        print(
            f"browser: {', '.join(p.relative_to(site).as_posix() for p in pages)}: "
            f"{len(found)} problem(s)"
        )
        problems += found
    for p in problems:
        print(f"  {p}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
