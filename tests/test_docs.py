"""The documentation site: it builds without warnings, its links resolve, and the generated
config reference lists every field of the schema (no more, no fewer).

The site is built once per module (``mkdocs build --strict``, as ``make docs`` does) into a
temporary folder; the checks then read the built HTML.
"""

import importlib.util
import os
import re
import subprocess
import sys
import types
import typing
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from pydantic import BaseModel

from ballplate_cli.config import SimulationConfig

ROOT = Path(__file__).resolve().parents[1]


def build_site(out: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    proc = build_site(out)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    return out


# --------------------------------------------------------------------------------------------
# Links
# --------------------------------------------------------------------------------------------

class _Page(HTMLParser):
    """The ids a page defines and the URLs it refers to (href and src)."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.urls: list[str] = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if key in ("id", "name") and value:
                self.ids.add(value)
            elif key in ("href", "src") and value is not None:
                self.urls.append(value)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def broken_links(site: Path) -> list[str]:
    """``page: url`` for every local href or src of the built HTML that does not resolve: a
    missing page, file or image, or an anchor the target page does not define."""
    site = site.resolve()
    pages = {p.resolve(): _parse(p) for p in site.rglob("*.html")}
    broken = []
    for page, parsed in pages.items():
        for url in parsed.urls:
            parts = urlsplit(url)
            if parts.scheme or parts.netloc:
                continue  # another site: not checked here
            path = unquote(parts.path)
            if not path:
                target = page
            else:
                target = (site / path.lstrip("/") if path.startswith("/") else page.parent / path).resolve()
                if target.is_dir():
                    target = target / "index.html"
            where = f"{page.relative_to(site)}: {url}"
            if target != site and site not in target.parents or not target.is_file():
                broken.append(where)
            elif parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    broken.append(where)
    return broken


def test_internal_links_resolve(site):
    pages = list(site.rglob("*.html"))
    assert len(pages) >= 10
    assert broken_links(site) == []


def test_link_check_finds_broken_links(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "index.html").write_text('<h2 id="here">x</h2><img src="../fig.png">'
                                               '<a href="../b/#nowhere">b</a><a href="#here">a</a>'
                                               '<a href="../c/">c</a><a href="https://x.org/">x</a>')
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "index.html").write_text('<h2 id="there">b</h2><a href="../a/#here">a</a>')
    assert sorted(broken_links(tmp_path)) == ["a/index.html: ../b/#nowhere", "a/index.html: ../c/",
                                              "a/index.html: ../fig.png"]


def test_readme_links_resolve():
    """The README's relative links (to the docs pages and figures) name existing files."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    local = [u for u in links if not urlsplit(u).scheme]
    assert len(local) >= 10
    missing = [u for u in local if not (ROOT / unquote(urlsplit(u).path)).is_file()]
    assert missing == []


# --------------------------------------------------------------------------------------------
# The config reference
# --------------------------------------------------------------------------------------------

def _models(annotation) -> list[type[BaseModel]]:
    """The config models an annotation holds (directly, in a union, in a list or a mapping)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _models(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType, list, dict, tuple):
        return [m for arg in typing.get_args(annotation) for m in _models(arg)]
    return []


def schema_paths(model: type[BaseModel] = SimulationConfig, prefix: str = "") -> set[str]:
    """Every dotted field path of the config schema, sections included."""
    out = set()
    for name, info in model.model_fields.items():
        path = prefix + name
        out.add(path)
        for sub in _models(info.annotation):
            out |= schema_paths(sub, path + ".")
    return out


_ROW = re.compile(r"<tr>\s*<td><code>([^<]+)</code></td>")


def documented_fields(html: str) -> set[str]:
    """The field paths in the first column of the config reference's tables."""
    return set(_ROW.findall(html))


def _config_reference(site: Path) -> str:
    return (site / "config-reference" / "index.html").read_text(encoding="utf-8")


def test_config_reference_lists_every_field(site):
    documented = documented_fields(_config_reference(site))
    fields = schema_paths()
    assert len(fields) >= 60
    assert sorted(fields - documented) == [], "fields of the schema missing from the reference"
    assert sorted(documented - fields) == [], "fields in the reference that the schema lacks"


def test_config_reference_check_finds_a_missing_field(site):
    html = _config_reference(site)
    row = re.compile(r"<tr>\s*<td><code>plant\.params\.r_b</code></td>.*?</tr>", re.S)
    assert row.search(html)
    assert schema_paths() - documented_fields(row.sub("", html)) == {"plant.params.r_b"}


def test_config_reference_shows_defaults_and_types(site):
    html = _config_reference(site)
    row = re.search(r"<tr>\s*<td><code>controller\.recovery_window</code></td>(.*?)</tr>", html, re.S)
    assert row and "<code>0.25</code>" in row.group(1) and "number (&gt; 0)" in row.group(1)
    row = re.search(r"<tr>\s*<td><code>controller\.kind</code></td>(.*?)</tr>", html, re.S)
    from ballplate_cli.control import registry
    assert all(f"<code>{kind}</code>" in row.group(1) for kind in registry.kinds())


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generator_refuses_an_undocumented_field():
    """A field its model's docstring does not describe stops the build (so the reference cannot
    fall behind the schema)."""
    hooks = _hooks()

    class Section(BaseModel):
        """A section.

        Parameters
        ----------
        a : float
            Described.
        """

        a: float = 1.0
        b: float = 2.0

    missing: list[str] = []
    fields = hooks._fields(Section, "demo.", missing)
    assert [f.path for f in fields] == ["demo.a", "demo.b"]
    assert missing == ["demo.b"]
    hooks.schema_fields()  # the real schema is fully described


def test_command_line_page_names_the_sweep_backends_there_are():
    """The ``--backend`` choices written in docs/cli.md are the engine's list, in its order."""
    from ballplate_cli.sweep_engine import BACKENDS

    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    written = re.findall(r"--backend ([a-z]+(?:\\\|[a-z]+)*)", text)
    assert written, "docs/cli.md no longer shows the --backend choices"
    for choice in written:
        assert tuple(choice.split("\\|")) == BACKENDS, choice
