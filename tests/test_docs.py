"""The documentation: the API pages against the packages' __all__, and the site checker itself.

The site is built by ``python -m sphinx -W -b html docs docs/_build/html`` (CI does it after the
tests) and checked by ``python docs/check_site.py docs/_build/html``; these tests check the page
generator and the checker on small inputs, and the built site when there is one.
"""

from __future__ import annotations

import importlib.util
import inspect
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
SITE = DOCS / "_build" / "html"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


apipages = _load("apipages", DOCS / "_ext" / "apipages.py")
check_site = _load("check_site", DOCS / "check_site.py")

DIRECTIVE = re.compile(r"^\.\. auto(function|class|data|exception):: (\S+)", re.M)
CURRENT = re.compile(r"^\.\. currentmodule:: (\S+)", re.M)
LINK = re.compile(r":obj:`([^`]+)`")


def _documented(pages_dir: Path) -> tuple[set[str], set[str]]:
    """Full names documented by the pages' autodoc directives, and the names they link to."""
    documented, linked = set(), set()
    for page in pages_dir.glob("*.rst"):
        text = page.read_text(encoding="utf-8")
        # split at each currentmodule: the directives below it name objects of that module
        marks = [(m.start(), m.group(1)) for m in CURRENT.finditer(text)]
        for i, (start, module) in enumerate(marks):
            end = marks[i + 1][0] if i + 1 < len(marks) else len(text)
            block = text[start:end]
            documented |= {f"{module}.{m.group(2)}" for m in DIRECTIVE.finditer(block)}
            linked |= {m.group(1).lstrip("~") for m in LINK.finditer(block)}
    return documented, linked


def test_every_name_of_every_all_is_on_an_api_page(tmp_path):
    """The generated reference pages against the __all__ lists, both ways: every exported name
    is documented once (under the shortest module that exports the same object) or linked to
    that documentation, and nothing is documented that no __all__ exports."""
    modules = apipages.public_modules()
    apipages.write_pages(tmp_path, modules)
    documented, linked = _documented(tmp_path)
    exported = {(m, n) for m, mod in modules.items() for n in apipages.exported(mod)}
    assert len(exported) > 300  # flume, model and data_synthetic all took part
    for top in apipages.PACKAGES:
        assert any(m == top or m.startswith(f"{top}.") for m, _ in exported), top
    missing = []
    for module, name in sorted(exported):
        obj = getattr(modules[module], name)
        if f"{module}.{name}" in documented:
            continue
        if inspect.ismodule(obj):  # a function shadowed by its submodule: the module's section
            assert obj.__name__ in modules and obj.__name__ in linked
            continue
        # a re-export: linked, and documented where the same object is exported under its name
        homes = [
            f"{m}.{name}"
            for m, mod in modules.items()
            if name in apipages.exported(mod) and getattr(mod, name) is obj
        ]
        here = [h for h in homes if h in documented]
        if len(here) != 1 or here[0] not in linked:
            missing.append(f"{module}.{name}")
    assert not missing, f"exported but not on the API pages: {missing}"
    exported_full = {f"{m}.{n}" for m, n in exported}
    assert documented <= exported_full, sorted(documented - exported_full)
    # every page is in the index, and every public module has a section
    index = (tmp_path / "index.rst").read_text(encoding="utf-8")
    for page in tmp_path.glob("*.rst"):
        if page.stem != "index":
            assert f"   {page.stem}\n" in index
    text = "".join(p.read_text(encoding="utf-8") for p in tmp_path.glob("*.rst"))
    for module in modules:
        assert f".. automodule:: {module}\n" in text


def test_pages_follow_a_changed_all(tmp_path, monkeypatch):
    """A name added to an __all__ appears on the next build, a removed one disappears, and
    unchanged pages are not rewritten."""
    import flume.report as report

    modules = apipages.public_modules()
    apipages.write_pages(tmp_path, modules)
    page = tmp_path / "flume.rst"
    before = {p: p.stat().st_mtime_ns for p in tmp_path.glob("*.rst")}
    monkeypatch.setattr(report, "__all__", [*report.__all__, "FLOW_NUMBER_UNITS"])
    monkeypatch.setattr(report, "__all__", [n for n in report.__all__ if n != "write_run_report"])
    apipages.write_pages(tmp_path, modules)
    text = page.read_text(encoding="utf-8")
    assert ".. autodata:: FLOW_NUMBER_UNITS" in text
    assert ".. autofunction:: write_run_report" not in text
    assert all(p.stat().st_mtime_ns == t for p, t in before.items() if p != page)


def _site(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    (site / "sub").mkdir(parents=True)
    (site / "img.png").write_bytes(b"\x89PNG")
    (site / "index.html").write_text(
        "<html><body><h1 id='top'>x</h1><a href='sub/page.html#here'>ok</a>"
        "<a href='sub/page.html#nowhere'>bad anchor</a><a href='gone.html'>bad</a>"
        "<img src='img.png'><img src='missing.png'><a href='https://example.org'>ext</a>"
        "<script src='https://cdn.example.org/x.js'></script><a href='#top'>self</a>"
        "<a href='sub/page.html#here'><code class='xref py'><span>found()</span></code></a>"
        "<code class='xref py py-func'><span class='pre'>lost()</span></code>"
        "</body></html>"
    )
    (site / "sub" / "page.html").write_text("<p id='here'>y</p><a href='../index.html'>up</a>")
    return site


def test_link_check_finds_broken_links_images_anchors_references_and_network_resources(tmp_path):
    problems = check_site.check_links(_site(tmp_path))
    text = "\n".join(problems)
    assert len(problems) == 5, text
    assert "gone.html" in text and "missing.png" in text and "'nowhere'" in text
    assert "unresolved reference lost()" in text and "found()" not in text
    assert "cdn.example.org/x.js from the network" in text
    assert "example.org'" not in text  # a plain link to a web site is allowed


@pytest.mark.skipif(check_site.find_chromium() is None, reason="chromium not installed")
def test_browser_check_sees_console_errors_and_broken_images(tmp_path):
    site = _site(tmp_path)
    good = site / "good.html"
    good.write_text("<html><body><img src='sub/ok.png'><p>fine</p></body></html>")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(1, 1))
    fig.savefig(site / "sub" / "ok.png")
    plt.close(fig)
    bad = site / "bad.html"
    bad.write_text(
        "<html><body><img src='missing.png'><script>console.error('boom')</script></body></html>"
    )
    browser = check_site.Browser()
    try:
        assert check_site.page_problems(browser, good) == []
        problems = check_site.page_problems(browser, bad)
    finally:
        browser.close()
    text = "\n".join(problems)
    assert "console error: boom" in text
    assert "broken image: missing.png" in text


@pytest.mark.skipif(not (SITE / "index.html").is_file(), reason="site not built")
def test_built_site_passes_the_checks():
    """When docs/_build/html exists (after `python -m sphinx -W -b html docs docs/_build/html`)."""
    assert check_site.check_links(SITE) == []
    problems, times = check_site.check_gallery(SITE, max_example_s=60.0)
    assert problems == [] and len(times) >= 8
    problems, n = check_site.check_api(SITE)
    assert problems == [] and n > 300
