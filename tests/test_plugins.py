"""Controllers from other packages: the ``ballplate.controllers`` entry-point group.

The plugin package is the one docs/adding-a-controller.md shows (its ``<!-- plugin: PATH -->``
blocks), installed the way pip leaves a package: the module plus a ``.dist-info`` folder with
its entry points, on a temporary path given to a ``ballplate`` process via PYTHONPATH. A
broken plugin is simulated in-process with a fake entry point.
"""

import json
import os
import subprocess
import sys
import tomllib
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from ballplate_cli.cli import app
from ballplate_cli.config import ConfigError, config_from_dict
from ballplate_cli.control import registry

ROOT = Path(__file__).resolve().parents[1]
CLI = "import sys; from ballplate_cli.cli import main; sys.argv[0] = 'ballplate'; main()"


def _plugin_blocks() -> dict[str, str]:
    from tests.test_readme_blocks import file_blocks

    blocks = {b.arg: b.body for b in file_blocks(ROOT / "docs" / "adding-a-controller.md")
              if b.mark == "plugin"}
    assert set(blocks) == {"tinylab_controllers.py", "pyproject.toml"}
    return blocks


def _install(site: Path) -> dict:
    """The documented plugin as an installed distribution in ``site``; its pyproject."""
    blocks = _plugin_blocks()
    project = tomllib.loads(blocks["pyproject.toml"])["project"]
    site.mkdir()
    (site / "tinylab_controllers.py").write_text(blocks["tinylab_controllers.py"])
    info = site / f"{project['name']}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\n"
                                   f"Version: {project['version']}\n")
    lines = []
    for group, eps in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{name} = {value}" for name, value in eps.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return project


def _ballplate(args, site: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    return subprocess.run([sys.executable, "-c", CLI, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def test_an_installed_plugin_runs_in_simulate_from_the_command_line(tmp_path):
    site = tmp_path / "site"
    project = _install(site)
    assert project["entry-points"][registry.PLUGIN_GROUP] == {"tiny_lqr": "tinylab_controllers:CONTROLLER"}
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "name": "tiny", "controller": {"kind": "tiny_lqr", "tiny": {"r": 20}},
        "setpoint": {"kind": "regulation"}, "duration": 4.0,
        "integrator": {"method": "rk4", "dt": 0.004}}))
    out = tmp_path / "out"
    proc = _ballplate(["simulate", str(cfg), "--out", str(out), "--json", "--no-figures"], site,
                      tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "not loaded" not in proc.stderr
    metrics = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert metrics["status"] == "stable"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stable" and summary["controller"] == "tiny_lqr"
    resolved = yaml.safe_load((out / "config.resolved.yaml").read_text())
    assert resolved["controller"]["kind"] == "tiny_lqr"
    assert resolved["controller"]["tiny"] == {"r": 20.0}  # its own section, checked and resolved
    assert (out / "trajectory.npz").exists()
    # its own section is validated with the field vocabulary of every other section
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"controller": {"kind": "tiny_lqr", "tiny": {"r": -1}}}))
    proc = _ballplate(["simulate", str(bad), "--out", str(tmp_path / "bad"), "--no-figures"],
                      site, tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].endswith(
        "bad.yaml: controller.tiny.r: must be > 0, got -1")


@pytest.fixture
def fake_plugins(monkeypatch):
    """Replace the installed entry points by the given ones for one test."""
    def use(*eps):
        monkeypatch.setattr(registry, "_entry_points", lambda: list(eps))
        registry.reset_plugins()

    yield use
    for kind in [k for k in registry._REGISTRY if k.startswith("plugin_test_")]:
        registry.unregister(kind)
    registry.reset_plugins()


def _ep(name: str, value: str) -> EntryPoint:
    return EntryPoint(name=name, value=value, group=registry.PLUGIN_GROUP)


def test_a_broken_plugin_is_one_line_and_other_commands_still_work(fake_plugins, capsys):
    fake_plugins(_ep("broken_lab", "no_such_module_for_ballplate:CONTROLLER"))
    assert "feedforward" in registry.kinds()  # loads the plugins: the broken one is skipped
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["ballplate: controller plugin 'broken_lab' (no_such_module_for_ballplate:CONTROLLER) "
                   "not loaded: ModuleNotFoundError: No module named 'no_such_module_for_ballplate'"]
    registry.kinds()
    assert capsys.readouterr().err == ""  # told once per process
    res = CliRunner().invoke(app, ["model", "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["controller"]["kind"] == "feedforward"
    with pytest.raises(ConfigError) as e:
        config_from_dict({"controller": {"kind": "lab_pid"}})
    assert e.value.field == "controller.kind"
    assert "unknown value 'lab_pid'" in e.value.message
    assert "controller plugin 'broken_lab' not loaded: ModuleNotFoundError" in e.value.message
    assert "\n" not in str(e.value)


def test_a_plugin_giving_no_controller_or_a_taken_kind_is_skipped(fake_plugins, capsys):
    fake_plugins(_ep("not_an_entry", "os.path:sep"),
                 _ep("taken", "tests.test_plugins:_taken_kind"),
                 _ep("plugin_fine", "tests.test_plugins:_two_entries"))
    assert registry.kinds()[-2:] == ("plugin_test_a", "plugin_test_b")
    err = capsys.readouterr().err
    assert "plugin 'not_an_entry' (os.path:sep) not loaded: TypeError: os.path:sep gives str" in err
    assert "plugin 'taken' (tests.test_plugins:_taken_kind) not loaded: ValueError: controller " \
           "kind 'integral' is already registered" in err
    assert "plugin_fine" not in err
    assert registry.label("plugin_test_a") == "plugin test A"


def _taken_kind():
    return registry.get("integral")


def _two_entries():
    from dataclasses import replace

    base = replace(registry.get("integral"), thesis=False)
    return [replace(base, kind="plugin_test_a", label="plugin test A"),
            replace(base, kind="plugin_test_b", label=None)]
