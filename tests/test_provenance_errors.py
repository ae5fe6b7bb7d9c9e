"""Provenance records and the one-line failure reporting shared by every command."""

import json
import re
import subprocess
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from ballplate_cli import __version__
from ballplate_cli.errors import UsageFailure, plural, run_guarded
from ballplate_cli.provenance import PACKAGES, build_provenance, package_versions, write_provenance

ROOT = Path(__file__).resolve().parents[1]


def test_build_provenance_fields():
    cfg = {"name": "x", "controller": {"kind": "integral"}}
    p = build_provenance(cfg, ["ballplate", "simulate", "a.yaml"])
    assert p["command"] == ["ballplate", "simulate", "a.yaml"]
    assert p["version"] == __version__
    assert p["config"] == cfg
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", p["created"])
    assert {"numpy", "scipy", "numba", "pandas"} <= set(p["packages"])
    assert p["python"].count(".") == 2 and p["machine"]["cpu_count"] >= 1
    json.dumps(p)  # plain JSON


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="not a git checkout")
def test_provenance_records_the_checkout_commit():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    assert build_provenance({})["git_commit"] == head


def test_write_provenance(tmp_path):
    path = write_provenance(tmp_path / "out", {"a": 1}, command=["ballplate", "x"])
    assert path == tmp_path / "out" / "provenance.json"
    obj = json.loads(path.read_text())
    assert obj["config"] == {"a": 1} and obj["command"] == ["ballplate", "x"]


def test_plural():
    assert plural(1, "run") == "1 run" and plural(0, "run") == "0 runs"
    assert plural(2, "entry", "entries") == "2 entries"


def _app(exc):
    app = typer.Typer()

    @app.command()
    def boom():
        def body():
            raise exc
        run_guarded(body, interrupted="stopped by you")

    @app.command()
    def other():  # a second command so "boom" is a sub-command
        pass

    return app


def test_internal_error_is_one_line_with_a_log_file(tmp_path, monkeypatch):
    monkeypatch.setenv("BALLPLATE_LOG_DIR", str(tmp_path))
    res = CliRunner().invoke(_app(ZeroDivisionError("float division\nby zero")), ["boom"])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "ZeroDivisionError: float division by zero" in lines[0]
    log = Path(lines[0].rsplit("traceback in ", 1)[1])
    assert log.parent == tmp_path and "Traceback" in log.read_text()
    assert "raise exc" in log.read_text()


@pytest.mark.parametrize("exc,status,needle", [
    (UsageFailure("--periods: bad"), 2, "error: --periods: bad"),
    (KeyboardInterrupt(), 130, "stopped by you"),
])
def test_usage_errors_and_interrupts(exc, status, needle):
    res = CliRunner().invoke(_app(exc), ["boom"])
    assert res.exit_code == status
    assert res.stderr.strip() == needle


def test_an_interrupt_inside_compiled_code_is_an_interruption(tmp_path, monkeypatch):
    """Ctrl-C while numba's loop calls back into Python arrives as a SystemError caused by the
    KeyboardInterrupt: the interruption line and status 130, not an internal error."""
    import ballplate_cli.errors as errors

    monkeypatch.setattr(errors, "_INTERRUPT_REPORTED", [False])
    monkeypatch.setenv("BALLPLATE_LOG_DIR", str(tmp_path))
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as inner:
            raise SystemError("CPUDispatcher returned a result with an exception set") from inner
    except SystemError as wrapped:
        exc = wrapped
    res = CliRunner().invoke(_app(exc), ["boom"])
    assert res.exit_code == 130, res.stderr
    assert res.stderr.strip().splitlines() == ["stopped by you"]
    assert not list(tmp_path.iterdir())  # no internal-error log



def test_package_versions_agree_with_importlib_metadata():
    from importlib import metadata

    want = {}
    for name in PACKAGES:
        try:
            want[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    assert package_versions() == want
    assert {"numpy", "scipy", "numba", "pyyaml"} <= set(want)


def test_package_versions_read_folder_names_first_path_entry_wins(tmp_path, monkeypatch):
    first, second = tmp_path / "a", tmp_path / "b"
    for folder in ("PyYAML-6.0.1.dist-info", "numpy-2.0.0.dist-info", "sympy.egg-info"):
        (first / folder).mkdir(parents=True)
    for folder in ("pyyaml-5.0.dist-info", "scipy-1.2.3-py3.11.egg-info"):
        (second / folder).mkdir(parents=True)
    monkeypatch.setattr("sys.path", [str(first), str(second), str(tmp_path / "missing")])
    got = package_versions(("pyyaml", "numpy", "scipy", "sympy", "pandas"))
    # sympy's egg-info folder names no version and has no metadata here: it is left out, as missing
    assert got == {"pyyaml": "6.0.1", "numpy": "2.0.0", "scipy": "1.2.3"}
