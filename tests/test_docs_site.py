"""The documentation site's generated parts (issue 16): API pages and summary tables."""

import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def api_pages(tmp_path_factory):
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    try:
        import lmicoop_api
    finally:
        sys.path.pop(0)
    folder = tmp_path_factory.mktemp("api")
    lmicoop_api.write_api_pages(folder)
    return lmicoop_api, folder


def test_every_public_name_has_a_reference_entry(api_pages):
    lmicoop_api, folder = api_pages
    documented = {p.stem for p in (folder / "generated").glob("*.rst")}
    for modname in lmicoop_api.NAMESPACES:
        mod = importlib.import_module(modname)
        page = (folder / f"{modname}.rst").read_text()
        names = getattr(mod, "__all__", None) or lmicoop_api._public(modname)
        for name in names:
            obj = getattr(mod, name)
            assert f"`~{modname}.{name}`" in page or f"`{name} <" in page, (modname, name)
            if lmicoop_api._kind(obj) == "module":
                continue
            # documented once: under this name, or under the first name it is exported as
            assert any(getattr(importlib.import_module(d.rsplit(".", 1)[0]), d.rsplit(".", 1)[1])
                       is obj for d in documented if d.rsplit(".", 1)[1] == name), (modname, name)


def test_no_public_name_is_listed_twice():
    """A name twice in one ``__all__`` makes a duplicated toctree entry (a warning, so the
    -W docs build fails); found by the fresh-clone CI run after a merge."""
    import pkgutil

    import lmicoop

    for info in pkgutil.walk_packages(lmicoop.__path__, "lmicoop."):
        names = getattr(importlib.import_module(info.name), "__all__", None) or []
        twice = sorted({n for n in names if names.count(n) > 1})
        assert not twice, (info.name, twice)


def test_a_name_shared_with_a_module_documents_the_function(api_pages):
    _, folder = api_pages
    assert ".. autofunction:: verify" in (folder / "generated" / "lmicoop.verify.rst").read_text()


def test_summary_table_text_markdown_and_escaped_html():
    from lmicoop.results import SummaryTable

    t = SummaryTable("<ch. 3>", (("eps, agent 1", None, 10.0, "> 10 (searched up to 10)", "-"),))
    assert "> 10 (searched up to 10)" in str(t)
    assert t.to_markdown().splitlines()[2].startswith("| quantity | thesis |")
    html = t._repr_html_()
    assert "&lt;ch. 3&gt;" in html and "&gt; 10 (searched up to 10)" in html
    assert "<td>10</td>" in html and "<td>-</td>" in html


def test_summary_table_from_results_puts_the_thesis_beside_ours():
    from lmicoop.results import ResultProtocol, SummaryTable

    class R(ResultProtocol):
        _SUMMARY = (("certified h", "h"),)
        h = 0.5623
        info = {"thesis": {"h": 0.0106}}
        certificate = None

    t = SummaryTable.from_results([R()], labels=["ch. 7"])
    assert t.rows[0] == ("ch. 7: certified h", 0.0106, 0.5623, None, None)
    assert t.rows[1][:3] == ("ch. 7: certificate", None, "-")
