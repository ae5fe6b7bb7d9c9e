"""The Python examples of the README and of the documentation pages run as doctests.

Every ``>>>`` example in README.md and docs/*.md runs, from the repository root; the
documentation's "Python API" page (docs/python-api.md) holds the bulk of them.
"""

import doctest
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _doctest(path: Path) -> doctest.DocTest:
    text = path.read_text(encoding="utf-8")
    name = path.relative_to(ROOT).as_posix()
    return doctest.DocTestParser().get_doctest(text, {}, name, name, 0)


def test_python_api_page_has_the_examples():
    assert len(_doctest(ROOT / "docs" / "python-api.md").examples) >= 15


@pytest.mark.parametrize("path", [p for p in DOC_FILES if _doctest(p).examples],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_python_examples(path, monkeypatch):
    monkeypatch.chdir(ROOT)
    test = _doctest(path)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {test.name} failed"
