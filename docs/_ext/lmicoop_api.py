"""Write the API reference pages from ``__all__`` of ``lmicoop`` and of each namespace.

Called by ``docs/conf.py`` at every build, so the reference always lists exactly the public
names (a name added to a namespace's ``__all__`` gets a page; a removed one loses it).  One
page per namespace with a table (name, kind, first docstring line) and one page per name
(``autoclass`` / ``autofunction`` / ``autodata``).  The pages are written by hand rather than by
``autosummary``'s importer because several public functions share their name with a module
(``lmicoop.verify``, ``lmicoop.corp.simulate``): autodoc resolves ``module.attribute``, the
autosummary importer would document the module.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path

#: the namespaces of the reference, in the order of the README
NAMESPACES = ("lmicoop", "lmicoop.corp", "lmicoop.robust", "lmicoop.switching",
              "lmicoop.delay", "lmicoop.microgrid", "lmicoop.scale", "lmicoop.examples")

TITLES = {
    "lmicoop": "lmicoop (``lc``): the kernel",
    "lmicoop.corp": "lc.corp: cooperative output regulation (ch. 2)",
    "lmicoop.robust": "lc.robust: robust CORP with internal models (ch. 3)",
    "lmicoop.switching": "lc.switching: switching topologies (ch. 4-5)",
    "lmicoop.delay": "lc.delay: time delays (ch. 6-7)",
    "lmicoop.microgrid": "lc.microgrid: microgrid secondary control (ch. 8)",
    "lmicoop.scale": "lc.scale: thousands of agents and sweeps",
    "lmicoop.examples": "lc.examples: the built-in thesis data",
}


def _public(modname: str) -> list[str]:
    mod = importlib.import_module(modname)
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [n for n, v in vars(mod).items() if not n.startswith("_")
                 and (inspect.isfunction(v) or inspect.isclass(v))
                 and getattr(v, "__module__", "") == modname]
    return sorted(names, key=str.lower)


def _kind(obj) -> str:
    if inspect.ismodule(obj):
        return "module"
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if callable(obj):
        return "function"
    return "data"


def _summary(obj) -> str:
    if _kind(obj) == "data":
        return f"constant ({type(obj).__name__})"
    doc = inspect.getdoc(obj) or ""
    line = doc.strip().split("\n\n")[0].replace("\n", " ").strip()
    line = line.replace("|", "\\|").replace("`", "")
    return line[:160] + (" ..." if len(line) > 160 else "")


def _title(text: str) -> str:
    return f"{text}\n{'=' * len(text)}\n"


def _object_page(modname: str, name: str, obj) -> str:
    full = f"{modname}.{name}"
    kind = _kind(obj)
    head = _title(f"{full.replace('lmicoop.', 'lc.', 1) if modname != 'lmicoop' else 'lc.' + name}")
    body = f".. currentmodule:: {modname}\n\n"
    if kind in ("class", "exception"):
        body += f".. autoclass:: {name}\n   :members:\n   :show-inheritance:\n"
    elif kind == "function":
        body += f".. autofunction:: {name}\n"
    else:
        body += f".. autodata:: {name}\n   :no-value:\n\n``{type(obj).__name__}``"
        if isinstance(obj, (tuple, list, frozenset, set, str, int, float)) and \
                len(repr(obj)) < 300:
            body += f": ``{obj!r}``"
        body += "\n"
    return head + "\n" + body


def _namespace_page(modname: str, names: list[str], mod, first: dict) -> str:
    out = [f".. _api-{modname}:\n", _title(TITLES.get(modname, modname)),
           f".. automodule:: {modname}\n   :no-members:\n   :no-index:\n",
           ".. list-table::\n   :header-rows: 1\n   :widths: 25 10 65\n",
           "   * - name\n     - kind\n     - summary"]
    toc = []
    for name in names:
        obj = getattr(mod, name)
        kind = _kind(obj)
        if kind == "module":
            ref = f":ref:`{name} <api-{obj.__name__}>`"
        else:
            role = {"class": "class", "exception": "exc", "function": "func"}.get(kind, "data")
            home = first.setdefault(id(obj), f"{modname}.{name}") if kind != "data" \
                else f"{modname}.{name}"
            if home == f"{modname}.{name}":
                ref = f":py:{role}:`~{modname}.{name}`"
                toc.append(home)
            else:  # the same object is documented once, under its first public name
                ref = f":py:{role}:`{name} <{home}>`"
                kind += f" (= ``{home.replace('lmicoop.', 'lc.', 1)}``)"
        summary = _summary(obj) if kind != "module" else f"namespace ``{obj.__name__}``"
        out.append(f"   * - {ref}\n     - {kind}\n     - {summary}")
    out.append("\n.. toctree::\n   :hidden:\n\n" + "\n".join(f"   generated/{t}" for t in toc))
    return "\n".join(out) + "\n"


def write_api_pages(folder: Path) -> list[Path]:
    """(Re)write ``folder/index.rst``, one page per namespace and per public name."""
    folder = Path(folder)
    gen = folder / "generated"
    gen.mkdir(parents=True, exist_ok=True)
    wanted = set()
    pages = []
    first: dict = {}  # id(object) -> its first public name (where it is documented)
    for modname in NAMESPACES:
        mod = importlib.import_module(modname)
        names = _public(modname)
        p = folder / f"{modname}.rst"
        _write(p, _namespace_page(modname, names, mod, first))
        pages.append(p)
        for name in names:
            obj = getattr(mod, name)
            kind = _kind(obj)
            if kind == "module" or (kind != "data" and first[id(obj)] != f"{modname}.{name}"):
                continue
            q = gen / f"{modname}.{name}.rst"
            wanted.add(q.name)
            _write(q, _object_page(modname, name, obj))
    for stale in gen.glob("*.rst"):
        if stale.name not in wanted:
            stale.unlink()
    index = [_title("API reference"),
             "Every public name of ``lmicoop`` (imported as ``lc``) and of its namespaces, "
             "generated from their ``__all__`` and docstrings at build time.\n",
             ".. toctree::\n   :maxdepth: 1\n\n" + "\n".join(f"   {m}" for m in NAMESPACES)]
    _write(folder / "index.rst", "\n".join(index) + "\n")
    return pages


def _write(path: Path, text: str) -> None:
    """Write only when changed, so that Sphinx re-reads only what changed."""
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
