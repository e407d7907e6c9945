"""Built-in thesis examples (problem data shipped in ``lmicoop/data``)."""

from __future__ import annotations

from importlib import resources

import yaml

from .model.io import ProblemFile, problem_from_dict
from .model.problems import CORP

__all__ = ["ch2_problem", "ch2_thesis_gains", "builtin_problem_file", "BUILTIN"]

BUILTIN = {"ch2": "ch2.yaml"}


def builtin_problem_file(name: str) -> ProblemFile:
    """The parsed problem file of a built-in example (``"ch2"``)."""
    from .errors import InputValueError

    if name not in BUILTIN:
        raise InputValueError(f"unknown example {name!r}; available: {sorted(BUILTIN)}")
    text = resources.files("lmicoop.data").joinpath(BUILTIN[name]).read_text()
    return problem_from_dict(yaml.safe_load(text), source=f"built-in example {name}")


def ch2_problem() -> CORP:
    """Example 2.6 of the thesis (four double integrators, dual-frequency leader)."""
    return builtin_problem_file("ch2").problem


def ch2_thesis_gains() -> dict:
    """Gains printed in Section 2.6: ``K1``, ``H``, ``G`` (transposed, 4x2), ``P = 1.5 I``."""
    return dict(builtin_problem_file("ch2").raw["thesis_gains"])
