"""The API reference pages, written from the packages' ``__all__`` at each build.

One page per public package (``flume``, ``flume.<subject>``, ``model``, ``model.intruder``,
``model.continuum``, ``data_synthetic``, ...): the package's own ``__all__`` first, then one section
per public module of the package with its ``__all__``. An object listed by several ``__all__``
(a package re-exporting a module's function) is documented once, under the shortest module name,
and linked from the others. A module or package
is public when no part of its dotted name starts with an underscore; ``__main__`` is left out.

The pages are generated, not written by hand, so that a name added to an ``__all__`` appears in the
reference without anyone editing a page; ``tests/test_docs.py`` checks that every name of every
``__all__`` is documented, and ``docs/check_site.py`` that it reached the built site.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

PACKAGES = ("flume", "model", "data_synthetic")


@dataclass
class Section:
    """What one module contributes to a page: the names documented there, and the full names of
    the objects it re-exports, which are documented elsewhere and only linked."""

    module: str
    documented: list[str] = field(default_factory=list)
    linked: list[str] = field(default_factory=list)


def public_modules(packages: tuple[str, ...] = PACKAGES) -> dict[str, ModuleType]:
    """Every public module and package of ``packages``, imported, by dotted name (sorted)."""
    out: dict[str, ModuleType] = {}
    for top in packages:
        pkg = importlib.import_module(top)
        out[top] = pkg
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{top}."):
            parts = info.name.split(".")
            if any(p.startswith("_") for p in parts):
                continue
            out[info.name] = importlib.import_module(info.name)
    return dict(sorted(out.items()))


def exported(module: ModuleType) -> list[str]:
    """The module's ``__all__`` (empty without one)."""
    return list(getattr(module, "__all__", ()))


def _is_package(module: ModuleType) -> bool:
    return hasattr(module, "__path__")


def page_of(name: str, modules: dict[str, ModuleType]) -> str:
    """The page a module belongs to: the package itself, or its nearest parent package."""
    mod = modules[name]
    if _is_package(mod):
        return name
    return name.rsplit(".", 1)[0]


def home_of(modules: dict[str, ModuleType]) -> dict[tuple[str, str], str]:
    """(module, name) -> the module under which that object is documented: of the public modules
    whose ``__all__`` lists the same object under the same name, the one with the shortest dotted
    name (a package before the modules it re-exports from). Each object is documented once."""
    owners: dict[tuple[str, int], list[str]] = {}
    objects: dict[int, object] = {}
    for mod_name, mod in modules.items():
        for n in exported(mod):
            obj = getattr(mod, n)
            objects[id(obj)] = obj
            owners.setdefault((n, id(obj)), []).append(mod_name)
    home: dict[tuple[str, str], str] = {}
    for (n, key), mods in owners.items():
        # model re-exports flume.material.Material: it stays documented in flume.
        top = (getattr(objects[key], "__module__", None) or "").split(".")[0]
        own = [m for m in mods if m.split(".")[0] == top] or mods
        # ``flume.campaign.aggregate`` is a module: its function ``aggregate`` is documented
        # in it rather than under the package, where the two full names would be the same.
        free = [m for m in own if f"{m}.{n}" not in modules] or own
        best = min(free, key=lambda m: (m.count("."), m))
        for m in mods:
            home[(m, n)] = best
    return home


def plan(modules: dict[str, ModuleType] | None = None) -> dict[str, list[Section]]:
    """Page name -> sections, the first for the package itself."""
    modules = modules or public_modules()
    home = home_of(modules)
    pages: dict[str, list[Section]] = {}
    for name, mod in modules.items():
        page = page_of(name, modules)
        sections = pages.setdefault(page, [])
        sec = Section(name)
        for n in exported(mod):
            obj = getattr(mod, n)
            if inspect.ismodule(obj):
                # A lazy package whose function shares its submodule's name: once the submodule
                # is imported, the attribute is the module. It has its own section.
                sec.linked.append(obj.__name__)
            elif home[(name, n)] == name:
                sec.documented.append(n)
            else:
                sec.linked.append(f"{home[(name, n)]}.{n}")
        if name == page:
            sections.insert(0, sec)
        else:
            sections.append(sec)
    return pages


def _directive(module: ModuleType, name: str) -> str:
    obj = getattr(module, name)
    if inspect.isclass(obj):
        if issubclass(obj, BaseException):
            return f".. autoexception:: {name}\n"
        return f".. autoclass:: {name}\n   :members:\n"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj):
        return f".. autofunction:: {name}\n"
    return f".. autodata:: {name}\n   :no-value:\n"


def render_page(page: str, sections: list[Section], modules: dict[str, ModuleType]) -> str:
    """The reStructuredText of one page."""
    title = f"``{page}``"
    out = [
        ".. This page is generated from __all__ by docs/_ext/apipages.py at each build.",
        "",
        title,
        "=" * len(title),
        "",
    ]
    for i, sec in enumerate(sections):
        mod = modules[sec.module]
        if i > 0:
            head = f"``{sec.module}``"
            out += [head, "-" * len(head), ""]
        out += [f".. automodule:: {sec.module}", "   :no-members:", ""]
        if i == 0 and sections[0].module == page and len(sections) > 1:
            subs = ", ".join(f":mod:`{s.module}`" for s in sections[1:])
            out += [f"Modules: {subs}.", ""]
        out += [f".. currentmodule:: {sec.module}", ""]
        if sec.linked:
            links = ", ".join(f":obj:`{target}`" for target in sec.linked)
            out += [f"Also exported here: {links}.", ""]
        for n in sec.documented:
            out += [_directive(mod, n)]
    return "\n".join(out).rstrip() + "\n"


def render_index(pages: dict[str, list[Section]]) -> str:
    out = [
        ".. This page is generated from __all__ by docs/_ext/apipages.py at each build.",
        "",
        "API reference",
        "=============",
        "",
        "Generated from the docstrings (numpydoc) of every name in the ``__all__`` of every public",
        "module of ``flume``, ``model`` and ``data_synthetic``. A name that a package re-exports",
        "is documented once, under the package.",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
    ]
    out += [f"   {page}" for page in pages]
    return "\n".join(out) + "\n"


def write_pages(out_dir: Path, modules: dict[str, ModuleType] | None = None) -> list[Path]:
    """Write ``index.rst`` and one page per package into ``out_dir``; files whose text is
    unchanged are not touched (so an incremental build re-reads only what changed), and pages of
    packages that no longer exist are removed."""
    modules = modules or public_modules()
    pages = plan(modules)
    out_dir.mkdir(parents=True, exist_ok=True)
    texts = {out_dir / "index.rst": render_index(pages)}
    for page, sections in pages.items():
        texts[out_dir / f"{page}.rst"] = render_page(page, sections, modules)
    for old in out_dir.glob("*.rst"):
        if old not in texts:
            old.unlink()
    for path, text in texts.items():
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
    return sorted(texts)


def _on_config_inited(app, config) -> None:
    # Before the source files are looked for, so that new pages are read in this build.
    write_pages(Path(app.srcdir) / "api")


def setup(app):
    app.connect("config-inited", _on_config_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
