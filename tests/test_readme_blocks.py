"""Every code block the README and the documentation present as runnable is run, as printed.

The blocks of README.md and of every page in docs/ (the README's guide and reference moved
there) are checked together. Conventions (an HTML comment on the line before a fence):

* ``<!-- not-run: reason -->``: illustrative (needs a cluster, takes hours); not run.
* ``<!-- slow: reason -->``: run only by the slow tests (``make test-slow``).
* ``<!-- file: PATH -->`` / ``<!-- append: PATH -->``: a recipe step; the block is written to
  (appended to) PATH of a copy of the package.
* ``<!-- plugin: PATH -->``: a file of the controller plugin package of
  docs/adding-a-controller.md, written to PATH of a temporary plugin folder and installed by
  ``tests/test_plugins.py``.

``python`` blocks with ``>>>`` are doctests (``tests/test_readme.py``). A ``bash`` block is run
line by line (``\\`` continues a line, ``#`` starts a comment) in a temporary folder holding
``configs/`` and ``studies/``; an untagged block right after it is its output, whose lines must
appear in order. An untagged block of ``$ command`` lines followed by their output is a
transcript: each command is run and its output compared.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from cli_in_process import run_cli

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.M | re.S)
_MARK = re.compile(r"<!-- (not-run|slow|file|append|plugin): (.+?) -->\s*$")
_COMMANDS = ("ballplate ", "dask ", "make ", "python ", "pip ")
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@dataclass
class Block:
    file: str
    line: int
    lang: str
    body: str
    mark: str | None
    arg: str | None
    output: "Block | None" = None

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def readme_blocks() -> list[Block]:
    """The fenced blocks of README.md and docs/*.md, in that order, with their marker and (for
    bash) their output block."""
    return [b for path in DOC_FILES for b in file_blocks(path)]


def file_blocks(path: Path) -> list[Block]:
    """The fenced blocks of one Markdown file."""
    text = path.read_text(encoding="utf-8")
    name = path.relative_to(ROOT).as_posix()
    blocks: list[Block] = []
    prev_end = None
    for m in _FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mark = _MARK.match(before)
        block = Block(name, text.count("\n", 0, m.start()) + 1, m.group(1), m.group(2),
                      mark.group(1) if mark else None, mark.group(2) if mark else None)
        if (not block.lang and blocks and blocks[-1].lang == "bash" and prev_end is not None
                and not text[prev_end:m.start()].strip()):
            blocks[-1].output = block
            prev_end = m.end()
            continue
        blocks.append(block)
        prev_end = m.end()
    return blocks


def _commands(body: str) -> list[str]:
    joined = re.sub(r"\\\n\s*", " ", body)
    out = []
    for line in joined.splitlines():
        line = line.split(" #", 1)[0].strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def _env(pythonpath: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(pythonpath), "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}",
            "COLUMNS": "200"}


def _folder(tmp_path: Path) -> Path:
    for sub in ("configs", "studies"):
        shutil.copytree(ROOT / sub, tmp_path / sub)
    return tmp_path


def _run(command: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    """The command line as printed; a ``ballplate`` command line runs in this process (the same
    arguments to the same app, without a fresh interpreter and its kernel loading), unless
    ``env`` puts another copy of the package first on the path."""
    argv = shlex.split(command)
    if argv[0] == "ballplate" and env.get("PYTHONPATH") == str(ROOT):
        return run_cli(*argv[1:], cwd=cwd, env={"COLUMNS": env["COLUMNS"]})
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _check_output(expected: str, proc: subprocess.CompletedProcess, where: str) -> None:
    lines = [ln.rstrip() for ln in (proc.stdout + proc.stderr).splitlines()]
    pos = 0
    for want in (ln.rstrip() for ln in expected.splitlines() if ln.strip()):
        try:
            pos = lines.index(want, pos) + 1
        except ValueError:
            raise AssertionError(f"{where}: printed line {want!r} not in the output:\n"
                                 + "\n".join(lines)) from None


def _bash_blocks(mark: str | None) -> list[Block]:
    return [b for b in readme_blocks() if b.lang == "bash" and b.mark == mark]


def test_every_block_is_run_or_says_why_not():
    blocks = readme_blocks()
    skipped = [b for b in blocks if b.mark == "not-run"]
    assert 1 <= len(skipped) <= 5, [(b.where, b.arg) for b in skipped]
    assert all(len(b.arg) > 10 for b in skipped)
    # the README's own example is run and its printed output compared
    assert any(b.file == "README.md" and b.lang == "bash" and b.mark is None and b.output
               for b in blocks)
    for b in blocks:
        assert b.lang in ("", "bash", "python", "yaml"), (b.where, b.lang)
        if b.lang == "python" and b.mark is None:
            assert ">>>" in b.body, f"{b.where}: a python block that is not a doctest " \
                                    "needs <!-- file: PATH --> or <!-- append: PATH -->"
        if not b.lang and not b.body.startswith("$ "):
            # text and sample output only; commands must be tagged bash (and run or marked)
            assert not b.body.lstrip().startswith(_COMMANDS), f"{b.where}: tag it bash"


def test_transcripts(tmp_path):
    folder = _folder(tmp_path)
    blocks = [b for b in readme_blocks() if not b.lang and b.body.startswith("$ ")]
    assert blocks
    for b in blocks:
        for chunk in re.split(r"^\$ ", b.body, flags=re.M)[1:]:
            command, _, expected = chunk.partition("\n")
            proc = _run(command, folder, _env(ROOT))
            assert proc.returncode == 2, (command, proc.stderr)
            _check_output(expected, proc, f"{b.where}: {command}")


def _run_bash_blocks(blocks: list[Block], tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    assert blocks
    done: dict[str, subprocess.CompletedProcess] = {}  # a command printed on two pages runs once
    for b in blocks:
        for command in _commands(b.body):
            if command not in done:
                done[command] = _run(command, folder, _env(ROOT))
            proc = done[command]
            assert proc.returncode == 0, f"{b.where}: {command}\n{proc.stderr}"
            if b.output is not None:
                _check_output(b.output.body, proc, b.where)


def test_bash_blocks(tmp_path):
    _run_bash_blocks(_bash_blocks(None), tmp_path)


@pytest.mark.slow
def test_slow_bash_blocks(tmp_path):
    _run_bash_blocks(_bash_blocks("slow"), tmp_path)


def _follow_recipe(tmp_path: Path) -> tuple[Path, str]:
    """Write the recipe's files into a copy of the package; the folder and the new kind."""
    folder = _folder(tmp_path)
    shutil.copytree(ROOT / "ballplate_cli", folder / "ballplate_cli")
    steps = [b for b in readme_blocks() if b.mark in ("file", "append")]
    assert [b.mark for b in steps] == ["file", "append"]
    for b in steps:
        path = folder / b.arg
        if b.mark == "file":
            assert not path.exists(), b.arg
            path.write_text(b.body, encoding="utf-8")
        else:
            path.write_text(path.read_text(encoding="utf-8") + "\n" + b.body, encoding="utf-8")
    return folder, re.search(r'ControllerType\("(\w+)"', steps[-1].body).group(1)


def test_adding_a_controller_recipe_registers(tmp_path):
    folder, kind = _follow_recipe(tmp_path)
    proc = _run(f"python -c 'from ballplate_cli.control import registry; "
                f"print(registry.get(\"{kind}\").kind)'", folder, _env(folder))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == kind


@pytest.mark.slow
def test_adding_a_controller_recipe(tmp_path):
    """The recipe, followed literally in a copy of the package, runs in simulate and a study."""
    folder, kind = _follow_recipe(tmp_path)
    env = _env(folder)
    (folder / "cfg.yaml").write_text(
        f"controller: {{kind: {kind}}}\nsetpoint: {{kind: regulation}}\nduration: 4\n", encoding="utf-8")
    proc = _run("ballplate simulate cfg.yaml --no-figures --out out", folder, env)
    assert proc.returncode == 0, proc.stderr
    assert f"{kind} on the coupled plant -> stable" in proc.stdout
    (folder / "study.yaml").write_text(
        f"name: own\nperiods: [6]\ncontrollers: [{kind}, integral]\nclaims: false\n"
        "curves: [{n: 2, d: 1}]\n", encoding="utf-8")
    proc = _run("ballplate study study.yaml --jobs 1 --backend serial --out st", folder, env)
    assert proc.returncode == 0, proc.stderr
    report = (folder / "st" / "report.md").read_text(encoding="utf-8")
    gains = next(line for line in report.splitlines() if "controller gains" in line)
    assert f"{kind}: its own design, not from the thesis" in gains
    assert "integral: thesis gains" in gains
    assert f"{kind}: thesis" not in gains
