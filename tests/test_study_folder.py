"""Study folders: safe names, provenance and identity, run_timeout in study files; helpers."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from ballplate_cli import study as S
from ballplate_cli.cli import app
from ballplate_cli.paths import inside, safe_name
from ballplate_cli.sweep_engine.folder import find_run, write_configs

runner = CliRunner()

STUDY = """name: {name}
base: {{plant: {{model: coupled}}, setpoint: {{kind: rose, r: 0.15}}}}
periods: {periods}
controllers: [feedforward]
curves:
  - {{n: 2, d: 1}}
run_timeout: 120
"""


@pytest.mark.parametrize("text, expected", [
    ("../../../somewhere", "somewhere"), ("..", "unnamed"), ("/etc/passwd", "etc_passwd"),
    ("Dürer folium", "Durer_folium"), ("a..b", "a.b"), ("", "unnamed"), ("ok-name_1", "ok-name_1"),
    ("x" * 300, "x" * 100),
])
def test_safe_name(text, expected):
    assert safe_name(text) == expected


def test_inside(tmp_path):
    assert inside(tmp_path / "a" / "b", tmp_path) and inside(tmp_path, tmp_path)
    assert not inside(tmp_path / ".." / "x", tmp_path)


def test_study_run_timeout_field(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(STUDY.format(name="t", periods='"5,6"'))
    assert S.load_study(p).run_timeout == 120.0
    for bad in ("0", "-1", "true", "'x'", ".inf"):
        p.write_text(STUDY.format(name="t", periods='"5,6"').replace("120", bad))
        with pytest.raises(ValueError, match="'run_timeout'"):
            S.load_study(p)


def test_find_run_by_unique_prefix(tmp_path):
    runs = [(0, "abc1230000000000", {"a": 1}), (1, "abc4560000000000", {"a": 2})]
    write_configs(tmp_path, runs)
    write_configs(tmp_path, runs)  # idempotent: no duplicate lines
    assert len((tmp_path / "configs.jsonl").read_text().splitlines()) == 2
    assert find_run(tmp_path, "abc4") == ("abc4560000000000", {"a": 2})
    with pytest.raises(KeyError, match="2 runs with id"):
        find_run(tmp_path, "abc")
    with pytest.raises(KeyError, match="no configs.jsonl"):
        find_run(tmp_path / "nope", "abc")


def test_study_folder_name_provenance_and_identity(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "s.yaml"
    p.write_text(STUDY.format(name="..", periods='"1,1.25"'))
    res = runner.invoke(app, ["study", str(p), "--backend", "serial"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "results" / "unnamed"
    assert (out / "report.md").exists() and (out / "runs.csv").exists()
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["config"]["study_file"] == str(p) and prov["git_commit"] is not None
    assert sorted(x.name for x in tmp_path.iterdir()) == ["results", "s.yaml"]
    p.write_text(STUDY.format(name="..", periods='"1,1.5"'))
    res = runner.invoke(app, ["study", str(p), "--backend", "serial"])
    assert res.exit_code == 2 and "holds a different sweep (they differ in periods" in res.output


def test_several_study_files_in_one_command(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(STUDY.format(name="first", periods='"1"'))
    b.write_text(STUDY.format(name="second", periods='"1.25"'))
    res = runner.invoke(app, ["study", str(a), str(b), "--backend", "serial", "--out", "both"])
    assert res.exit_code == 0, res.output
    for name, period in (("first", 1.0), ("second", 1.25)):  # one folder per study, by name
        rows = (tmp_path / "both" / name / "runs.csv").read_text().splitlines()
        assert len(rows) == 2 and f",{period:g}," in rows[1]
        assert (tmp_path / "both" / name / "report.md").exists()
    assert "first/report.md" in res.output and "second/report.md" in res.output

    # a bad file anywhere stops the command before any run; so do two studies of one name
    bad = tmp_path / "bad.yaml"
    bad.write_text(STUDY.format(name="third", periods='"1"').replace("feedforward", "feedforwrd"))
    res = runner.invoke(app, ["study", str(a), str(bad), "--backend", "serial", "--out", "new"])
    assert res.exit_code == 2 and str(bad) in res.output and not (tmp_path / "new").exists()
    twin = tmp_path / "twin.yaml"
    twin.write_text(STUDY.format(name="first", periods='"1.5"'))
    res = runner.invoke(app, ["study", str(a), str(twin), "--backend", "serial", "--out", "new"])
    assert res.exit_code == 2 and "give each study its own name" in res.output
    assert not (tmp_path / "new").exists()


def test_workers_are_started_ahead_only_for_runs_still_to_do(tmp_path, monkeypatch):
    from ballplate_cli.study import commands
    from ballplate_cli.study.expansion import study_configs
    from ballplate_cli.study.spec import load_study
    from ballplate_cli.sweep_engine import pool
    from ballplate_cli.sweep_engine.guard import resolve_all

    monkeypatch.chdir(tmp_path)
    p = tmp_path / "s.yaml"
    p.write_text(STUDY.format(name="ahead", periods='"1,1.25"'))
    configs, fields = study_configs(load_study(p))
    plans = [(resolve_all(configs, str(p)), tmp_path / "results" / "ahead", fields)]
    started = []
    monkeypatch.setattr(pool, "start_workers", lambda fn, n, cfgs: started.append((n, len(cfgs))))
    commands._start_workers(plans, jobs=4, retry_errors=False)
    assert started == [(2, 1)]  # two runs to do: two workers, told of one config per loop
    res = runner.invoke(app, ["study", str(p), "--backend", "serial"])
    assert res.exit_code == 0, res.output
    started.clear()
    commands._start_workers(plans, jobs=4, retry_errors=False)
    assert started == []  # every run recorded: no worker is started for nothing


def test_a_refused_study_leaves_no_worker_running(tmp_path, monkeypatch):
    """The workers started while the study file is read are stopped when it is refused."""
    from ballplate_cli.study import commands
    from ballplate_cli.sweep_engine import pool

    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text(STUDY.format(name="b", periods='"1"').replace("feedforward", "feedforwrd"))
    started = []
    real = pool.start_workers
    monkeypatch.setattr(pool, "start_workers", lambda *a, **k: started.append(real(*a, **k)))
    res = runner.invoke(app, ["study", str(bad), "--jobs", "2"])
    assert res.exit_code == 2 and "feedforwrd" in res.output
    assert started == [2]  # started while the file was read ...
    assert pool.idle_workers(commands.RUN_CONFIG) == 0  # ... and stopped when it was refused
    assert not (tmp_path / "results").exists()


def test_the_sweep_function_started_by_name_is_the_one_the_sweep_runs():
    from ballplate_cli.runner import run_config
    from ballplate_cli.study import commands
    from ballplate_cli.sweep_engine.worker import _resolve, function_name

    assert function_name(run_config) == commands.RUN_CONFIG
    assert _resolve(commands.RUN_CONFIG) is run_config


def test_the_report_libraries_are_imported_meanwhile_and_ready_after_the_runs(tmp_path, monkeypatch):
    """``_importing_meanwhile`` imports its modules in a thread of its own while the body runs
    and has them imported when the body ends; a module that cannot be imported is left to
    the place that uses it; an error in the body is not held up by the imports."""
    import sys

    from ballplate_cli.study import commands

    (tmp_path / "meanwhile_mod.py").write_text(
        "import threading\nTHREAD = threading.current_thread().name\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "meanwhile_mod", raising=False)
    with commands._importing_meanwhile(["no_such_module_here", "meanwhile_mod"]):
        body_thread = __import__("threading").current_thread().name
    assert sys.modules["meanwhile_mod"].THREAD == "ballplate-report-imports" != body_thread
    with pytest.raises(RuntimeError, match="the runs failed"):
        with commands._importing_meanwhile(["json"]):  # imported already: nothing to do
            raise RuntimeError("the runs failed")
    assert all(m in commands.REPORT_LIBRARIES for m in ("pandas", "markdown_it"))
