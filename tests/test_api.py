"""The public API: every exported name resolves and is documented; the CLI is documented."""

import inspect
import re
from pathlib import Path

import pytest

import lmicoop as lc
from lmicoop.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", lc.__all__)
def test_exported_names_resolve_and_have_docstrings(name):
    obj = getattr(lc, name)
    if inspect.ismodule(obj) or inspect.isclass(obj) or inspect.isfunction(obj):
        assert (obj.__doc__ or "").strip(), f"{name} has no docstring"


def test_every_cli_command_is_in_the_readme():
    readme = (ROOT / "README.md").read_text()
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for cmd in sub.choices:
        assert re.search(rf"lmicoop {cmd}\b", readme), f"`lmicoop {cmd}` not documented"


def test_quick_start_has_exactly_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    cmds = [ln.split("#")[0].strip() for ln in block.strip().splitlines() if ln.strip()]
    assert len(cmds) == 2
    ci = (ROOT / ".ci" / "run").read_text()
    assert cmds[1] in ci


def test_unknown_keyword_options_are_rejected(ch2):
    with pytest.raises(lc.InputValueError, match="unknown option"):
        lc.design_corp(ch2, decay=3)
    with pytest.raises(TypeError):
        lc.simulate(None, t_end=3)  # keyword-only options: a typo is an error, not ignored
