"""Import plumbing: names loaded on first use, and the old import paths kept for one release.

:func:`lazy` gives a package a module ``__getattr__`` that imports a name's module on first
use, so that importing a room (``lmicoop.corp``) never imports a solver; verifying a
certificate must never import cvxpy.

Up to 0.1.0 the package was cut by layer (``model/``, ``synthesis/``, ``analysis/``,
``simulation/`` and ``reports_*.py`` at the root); now it is cut by problem class
(``corp/``, ``robust/``, ``switching/``, ``delay/``, ``microgrid/``, ``scale/``) over a
shared kernel. Importing an old path still works but emits a :class:`DeprecationWarning`
naming the new one, and yields *the same module object* (so monkeypatching an old path patches
the code that runs).

The aliases are served by an import hook rather than by files at the old paths, so that no
file of the old layout remains (git follows each moved file to its new place).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: old module -> new module
MOVED: dict[str, str] = {
    # ch. 2 -> corp/
    "lmicoop.design": "lmicoop.corp.design",
    "lmicoop.checks": "lmicoop.corp.checks",
    "lmicoop.synthesis.stabilize": "lmicoop.corp.stabilize",
    "lmicoop.synthesis.observer": "lmicoop.corp.observer",
    "lmicoop.synthesis.regulator": "lmicoop.corp.regulator",
    "lmicoop.synthesis.closed_loop": "lmicoop.corp.closed_loop",
    "lmicoop.synthesis.corp_certificate": "lmicoop.corp.claims",
    "lmicoop.synthesis.gains": "lmicoop.corp.gains",
    "lmicoop.synthesis.evidence": "lmicoop.corp.evidence",
    "lmicoop.simulation.static": "lmicoop.corp.simulate",
    "lmicoop.reports": "lmicoop.corp.thesis",
    # ch. 3 -> robust/
    "lmicoop.model.uncertainty": "lmicoop.robust.uncertainty",
    "lmicoop.synthesis.internal_model": "lmicoop.robust.internal_model",
    "lmicoop.synthesis.robust": "lmicoop.robust",  # split: every public name
    "lmicoop.simulation.robust": "lmicoop.robust.simulate",
    "lmicoop.reports_ch3": "lmicoop.robust.thesis",
    # ch. 4-5 -> switching/
    "lmicoop.model.switching": "lmicoop.switching.topology",
    "lmicoop.synthesis.switching": "lmicoop.switching",  # split: every public name
    "lmicoop.analysis.switching": "lmicoop.switching.floquet",
    "lmicoop.simulation.switched": "lmicoop.switching.simulate",
    "lmicoop.reports_ch45": "lmicoop.switching.thesis",
    # ch. 6-7 -> delay/
    "lmicoop.model.delays": "lmicoop.delay.systems",
    "lmicoop.synthesis.delay_lmi": "lmicoop.delay",  # split: every public name
    "lmicoop.synthesis.delay_thesis": "lmicoop.delay.closed_forms",
    "lmicoop.analysis.delay_spectrum": "lmicoop.delay.spectrum",
    "lmicoop.simulation.delay": "lmicoop.delay.simulate",
    "lmicoop.delay_cli": "lmicoop.delay.cli",
    "lmicoop.reports_delay": "lmicoop.delay.thesis",
    # ch. 8 -> microgrid/
    "lmicoop.reports_ch8": "lmicoop.microgrid.thesis",
    # many agents -> scale/
    "lmicoop.simulation.vectorized": "lmicoop.scale.simulate",
    "lmicoop.generators": "lmicoop.scale.generators",
    "lmicoop.sweep": "lmicoop.scale.sweep",
}

#: old packages that no longer exist: importing them gives an empty namespace whose
#: sub-modules are the aliases above
REMOVED_PACKAGES: dict[str, str] = {
    "lmicoop.synthesis": "lmicoop.corp / lmicoop.robust / lmicoop.switching / lmicoop.delay",
    "lmicoop.simulation": "the simulate module of each room (e.g. lmicoop.corp.simulate)",
    "lmicoop.analysis": "lmicoop.switching / lmicoop.delay",
}


def _warn(old: str, new: str) -> None:
    # _warn <- exec_module <- (import machinery, skipped by warnings) <- the importing line;
    # so the warning names the line that used the old path
    warnings.warn(f"{old} has moved to {new}; the old path will be removed in the next release",
                  DeprecationWarning, stacklevel=3)


class _AliasLoader(importlib.abc.Loader):
    """Loader of an old path: the module *is* the new module (or an empty old package)."""

    def __init__(self, old: str):
        self.old = old
        self.spec = None

    def create_module(self, spec):
        if self.old in REMOVED_PACKAGES:
            mod = types.ModuleType(spec.name, f"Deprecated; see {REMOVED_PACKAGES[self.old]}.")
            mod.__path__ = []
            return mod
        module = importlib.import_module(MOVED[self.old])
        self.spec = module.__spec__
        return module

    def exec_module(self, module):
        if self.old in MOVED:
            module.__spec__ = self.spec  # the import system set it to the alias's spec
            _warn(self.old, MOVED[self.old])


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED or fullname in REMOVED_PACKAGES:
            return importlib.util.spec_from_loader(
                fullname, _AliasLoader(fullname), is_package=fullname in REMOVED_PACKAGES)
        return None


def lazy(package: str, names: dict[str, str], eager: dict):
    """``__getattr__`` and ``__dir__`` for *package*: ``names`` maps a public name to the
    sub-module (relative, e.g. ``".design"``) that defines it; a sub-module name maps to
    ``""`` (``lc.corp.design`` is the module)."""

    def __getattr__(name):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        where = names[name]
        if where == "":
            value = importlib.import_module(f"{package}.{name}")
        else:
            value = getattr(importlib.import_module(where, package), name)
        eager[name] = value
        return value

    def __dir__():
        return sorted(set(eager) | set(names))

    return __getattr__, __dir__


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
