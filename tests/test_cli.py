"""End-to-end CLI tests: model, simulate on every Chapter 3 config, errors, sweep, smoke study."""

import json
import re
import subprocess
import sys
from html import unescape
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from child_signals import default_sigint
from cli_in_process import run_cli
from typer.testing import CliRunner

from ballplate_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
runner = CliRunner()


def test_model_json_has_the_1_20_matrices():
    res = runner.invoke(app, ["model", "--json"])
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert set(obj) >= {"params", "A", "B", "eigenvalues"}
    A, B = np.array(obj["A"]), np.array(obj["B"])
    assert A.shape == (8, 8) and B.shape == (8, 2)
    assert A[1, 0] == pytest.approx(-1.8786, rel=5e-4) and A[3, 2] == pytest.approx(31.3281, rel=5e-4)
    assert B[1, 0] == pytest.approx(-0.8511, rel=5e-4) and B[7, 1] == pytest.approx(9.1798, rel=5e-4)
    ev = np.array(obj["eigenvalues"])
    assert ev.shape == (8, 2) and ev[:, 0].max() > 0  # open-loop unstable
    assert obj["params"]["m_b"] == 0.225


def test_model_text_output():
    res = runner.invoke(app, ["model"])
    assert res.exit_code == 0 and "31.3176" in res.stdout and "Open-loop eigenvalues" in res.stdout


@pytest.mark.parametrize("cfg", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_simulate_every_config(cfg, tmp_path):
    res = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path), "--json", "--no-figures"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    for k in ("status", "failure_time", "lsed_normalized", "max_error", "peak_torque", "saturated_fraction", "wall_time"):
        assert k in s
    assert s["status"] in ("stable", "diverged", "off_plate", "solver_failed")
    assert (tmp_path / "trajectory.npz").exists() and (tmp_path / "summary.json").exists()


def test_simulate_writes_figures(tmp_path):
    cfg = ROOT / "configs" / "fig3_12_sliding_mode_quadrifolium_6s.yaml"
    res = runner.invoke(app, ["simulate", str(cfg), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for f in ("time_series.png", "ball_path.png", "sliding.png"):
        assert (tmp_path / f).stat().st_size > 10_000
    assert "stable" in res.stdout and "LSED" in res.stdout


def _run_cli(*args, cwd):
    """The real entry point in a fresh interpreter (the bad-YAML refusal and provenance reruns; the
    other refusals run in process, :func:`cli_in_process.run_cli`)."""
    return subprocess.run([sys.executable, "-m", "ballplate_cli.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("args,needle", [
    (["--set", "controller.kind=pid"], "controller.kind: unknown value 'pid'; allowed:"),
    (["--set", "controller.tau=-1"], "controller.tau"),
    (["--set", "setpoint.period=0"], "setpoint.period"),
    (["--set", "plant.model=quadratic"], "plant.model"),
    (["--set", "controller.bogus=1"], "unknown field"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, args, needle):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    out = tmp_path / "out"
    p = run_cli("simulate", str(cfg), "--out", str(out), *args, cwd=tmp_path)
    assert p.returncode == 2
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert str(cfg) in p.stderr
    assert not out.exists()


def test_bad_yaml_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  kind: [unclosed\n")
    p = _run_cli("simulate", str(bad), cwd=tmp_path)
    assert p.returncode == 2 and "bad.yaml" in p.stderr and "Traceback" not in p.stderr


def test_bad_sweep_spec(tmp_path):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    p = run_cli("sweep", str(cfg), "--periods", "10:3", "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr and not (tmp_path / "s").exists()
    p = run_cli("sweep", str(cfg), "--grid", "controller.kind=integral,pid", "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert p.returncode == 2 and "pid" in p.stderr and not (tmp_path / "s").exists()


def test_sweep_periods_and_grid(tmp_path):
    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    args = ["sweep", str(cfg), "--periods", "5,6", "--grid", "controller.kind=integral,feedforward",
            "--set", "integrator.dt=0.002", "--jobs", "2", "--out", str(tmp_path / "s")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    df = pd.read_csv(tmp_path / "s" / "runs.csv")
    assert len(df) == 4 and df["run_id"].is_unique
    assert {"controller.kind", "setpoint.period", "status", "lsed_normalized", "wall_time"} <= set(df.columns)
    ff6 = df[(df["controller.kind"] == "feedforward") & (df["setpoint.period"] == 6)]
    in6 = df[(df["controller.kind"] == "integral") & (df["setpoint.period"] == 6)]
    assert float(ff6["lsed_normalized"].iloc[0]) * 10 < float(in6["lsed_normalized"].iloc[0])
    # rerun: nothing new is run, table identical
    res2 = runner.invoke(app, args)
    assert res2.exit_code == 0
    df2 = pd.read_csv(tmp_path / "s" / "runs.csv")
    pd.testing.assert_frame_equal(df.drop(columns="wall_time"), df2.drop(columns="wall_time"))


#: Words about how the package was made, which have no place in what a study writes: a tracker
#: reference ("issue 12", "issue #12"), goal talk ("target", "missed") and branch labels ("h3",
#: "H4"). Whole words only, so "targeted" or "h34" would not count and "<h4>" headings are
#: stripped with the other markup first.
PROCESS_WORDS = re.compile(r"\bissues?\s*#?\s*\d+\b|\btargets?\b|\bmissed\b|\bh[34]\b", re.IGNORECASE)


def _visible_text(html: str) -> str:
    """The text of an HTML page: no style sheet, embedded images (base64) or tags."""
    html = re.sub(r"<style\b.*?</style>", " ", html, flags=re.DOTALL | re.IGNORECASE)
    html = re.sub(r"data:[\w/+.-]+;base64,[A-Za-z0-9+/=]+", " ", html)
    return unescape(re.sub(r"<[^>]*>", " ", html))


def test_process_words_pattern():
    for text in ("see issue 12", "Issue #3", "the target", "missed it", "branch h3", "(H4)"):
        assert PROCESS_WORDS.search(text), text
    for text in ("targeted", "issues", "h34", "th3", "dismissed", "T_r = 3.75 s", "Fig 4.1"):
        assert not PROCESS_WORDS.search(text), text
    assert not PROCESS_WORDS.search(_visible_text('<h4>Fig 4.1</h4><style>h3 {}</style>'
                                                  '<img src="data:image/png;base64,a/h3/b+==">'))


def test_smoke_study_end_to_end(tmp_path):
    res = runner.invoke(app, ["study", str(ROOT / "studies" / "smoke.yaml"), "--out", str(tmp_path / "smoke"), "--jobs", "2"])
    assert res.exit_code == 0, res.output
    rep = (tmp_path / "smoke" / "report.md").read_text()
    assert "| claim |" in rep and "lsed_quadrifolium.png" in rep
    df = pd.read_csv(tmp_path / "smoke" / "runs.csv")
    assert len(df) == 6
    assert (df.loc[df["controller.kind"] == "feedforward", "status"] == "stable").all()
    for name in ("report.md", "report.html", "claims.csv", "summary.csv"):
        text = (tmp_path / "smoke" / name).read_text(encoding="utf-8")
        if name.endswith(".html"):
            text = _visible_text(text)
        found = [m.group(0) for m in PROCESS_WORDS.finditer(text)]
        assert not found, f"{name}: {found}"


def test_sweep_expands_the_raw_config_so_per_kind_defaults_follow_the_grid():
    """Gridding controller.kind must give each kind its own thesis tau (1 s or 2 s)."""
    from ballplate_cli.config import load_raw_config
    from ballplate_cli.sweep_engine.grid import expand
    from ballplate_cli.sweep_engine.guard import resolve_all

    cfg = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"
    raw = load_raw_config(cfg)
    resolved = resolve_all(expand(raw, [("controller.kind", ["integral", "sliding_mode", "feedforward"])]), str(cfg))
    assert [r["controller"]["tau"] for r in resolved] == [1.0, 2.0, 1.0]


# ------------------------------------------------------------------------------------------
# simulate: clean folders, provenance, warnings, --strict, exports; model; option errors
# ------------------------------------------------------------------------------------------
SM6 = ROOT / "configs" / "fig3_12_sliding_mode_quadrifolium_6s.yaml"
IN6 = ROOT / "configs" / "fig3_07_integral_quadrifolium_6s.yaml"
FF6 = ROOT / "configs" / "fig3_28_feedforward_quadrifolium_6s.yaml"


def test_simulate_replaces_its_own_files_and_keeps_others(tmp_path):
    out = tmp_path / "run"
    short = ["--set", "duration=2", "--set", "metrics.discard_periods=0"]  # quick figures
    assert runner.invoke(app, ["simulate", str(SM6), "--out", str(out), *short]).exit_code == 0
    assert (out / "sliding.png").exists()
    (out / "notes.txt").write_text("mine")
    res = runner.invoke(app, ["simulate", str(IN6), "--out", str(out), *short])
    assert res.exit_code == 0, res.output
    assert not (out / "sliding.png").exists() and (out / "time_series.png").exists()
    res = runner.invoke(app, ["simulate", str(IN6), "--out", str(out), "--no-figures", *short])
    assert res.exit_code == 0 and not list(out.glob("*.png"))
    assert (out / "notes.txt").read_text() == "mine"


def test_simulate_records_the_real_folder_and_provenance(tmp_path):
    out = tmp_path / "elsewhere"
    p = _run_cli("simulate", str(FF6), "--out", str(out), "--no-figures", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    import yaml

    resolved = yaml.safe_load((out / "config.resolved.yaml").read_text())
    assert resolved["output"]["dir"] == out.as_posix()
    assert json.loads(p.stdout)["out_dir"] == str(out)
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["command"] == ["ballplate", "simulate", str(FF6), "--out", str(out),
                               "--no-figures", "--json"]
    assert prov["config"] == resolved
    assert {"version", "git_commit", "created", "python", "packages", "machine"} <= set(prov)
    assert {"numpy", "scipy", "numba", "pandas"} <= set(prov["packages"])
    # the recorded command reproduces the folder's results
    again = _run_cli(*prov["command"][1:], cwd=tmp_path)
    assert again.returncode == 0
    a, b = json.loads(p.stdout), json.loads(again.stdout)
    assert a["lsed_normalized"] == b["lsed_normalized"] and a["status"] == b["status"]


def test_simulate_warns_once_per_ignored_setting_and_summarizes_what_applied(tmp_path):
    res = runner.invoke(app, ["simulate", str(IN6), "--out", str(tmp_path), "--no-figures",
                              "--set", "integrator.dt=0.004", "--set", "controller.sliding.lam=3"])
    assert res.exit_code == 0, res.output
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 2
    assert "integrator.dt is ignored by the adaptive method dopri5" in warnings[0]
    assert "controller.sliding.lam" in warnings[1]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert "dt" not in s and "measurement" not in s and s["rtol"] == 1e-5 and s["tau"] == 1.0


def test_simulate_strict_exits_3_on_an_unstable_run(tmp_path):
    args = ["simulate", str(IN6), "--out", str(tmp_path), "--no-figures", "--set", "setpoint.period=3"]
    res = runner.invoke(app, args + ["--strict"])
    assert res.exit_code == 3 and "--strict: the run is" in res.stderr
    assert (tmp_path / "summary.json").exists()
    assert runner.invoke(app, args).exit_code == 0
    assert runner.invoke(app, ["simulate", str(FF6), "--out", str(tmp_path), "--no-figures",
                               "--strict"]).exit_code == 0


def test_simulate_exports_resampled_csv_and_parquet(tmp_path):
    res = runner.invoke(app, ["simulate", str(FF6), "--out", str(tmp_path), "--no-figures",
                              "--export", "csv", "--export", "parquet", "--set", "output.rate=20"])
    assert res.exit_code == 0, res.output
    csv = pd.read_csv(tmp_path / "trajectory.csv", float_precision="round_trip")
    pq = pd.read_parquet(tmp_path / "trajectory.parquet")
    assert len(csv) == len(pq) == 24 * 20 + 1
    np.testing.assert_allclose(csv["t"], np.arange(481) / 20.0, atol=1e-12)
    np.testing.assert_array_equal(csv["x"], pq["x"])
    from ballplate_cli.loop.trajectory import Trajectory

    assert Trajectory.load(tmp_path / "trajectory.npz").t.size == 481
    bad = runner.invoke(app, ["simulate", str(FF6), "--out", str(tmp_path / "x"), "--export", "xlsx"])
    assert bad.exit_code == 2 and bad.stderr.strip().startswith("error: --export: unknown format")


def test_simulate_interrupted_is_one_line_exit_130(tmp_path, monkeypatch):
    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr("ballplate_cli.runner.run_simulation_config", interrupted)
    res = runner.invoke(app, ["simulate", str(FF6), "--out", str(tmp_path / "o")])
    assert res.exit_code == 130 and res.stderr.strip().splitlines()[-1].startswith("interrupted")
    assert not (tmp_path / "o").exists()


def test_internal_error_in_a_command_is_one_line_with_a_log(tmp_path, monkeypatch):
    monkeypatch.setenv("BALLPLATE_LOG_DIR", str(tmp_path / "logs"))

    def broken(cfg):
        raise RuntimeError("kernel exploded")

    monkeypatch.setattr("ballplate_cli.runner.run_simulation_config", broken)
    res = runner.invoke(app, ["simulate", str(FF6), "--out", str(tmp_path / "o")])
    last = res.stderr.strip().splitlines()[-1]
    assert res.exit_code == 1 and "RuntimeError: kernel exploded; traceback in" in last
    assert "Traceback" in Path(last.rsplit("traceback in ", 1)[1]).read_text()


def test_version_and_short_help():
    res = runner.invoke(app, ["--version"])
    from ballplate_cli import __version__

    assert res.exit_code == 0 and res.stdout.strip() == f"ballplate {__version__}"
    for args in (["-h"], ["simulate", "-h"], ["model", "-h"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0 and "Usage" in res.stdout


@pytest.mark.parametrize("args,needle", [
    (["simulate"], "Missing argument"),
    (["sweep", "x.yaml", "--jobs", "abc"], "'--jobs'"),
    (["simulate", "x.yaml", "--bogus"], "--bogus"),
    (["simulte", "x.yaml"], "Did you mean 'simulate'"),
    (["model", "--axle-order", "middle"], "--axle-order: unknown value 'middle'"),
    (["model", "--set", "m_bb=1"], "plant.params.m_bb: unknown field"),
    (["model", "--bode", "plot.pdf"], "--bode: expected a .png"),
])
def test_option_errors_are_one_line_exit_2(args, needle, tmp_path):
    p = run_cli(*args, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], p.stderr


def test_model_labels_gains_and_poles_of_the_configured_controller():
    res = runner.invoke(app, ["model", "--config", str(IN6), "--json"])
    obj = json.loads(res.stdout)
    c = obj["controller"]
    assert c["kind"] == "integral" and c["gains_source"] == "lqr"
    assert c["gain_components"]["K1"] == ["int_e_x", "e_x", "e_x_dot", "beta", "beta_dot"]
    poles = np.array(c["closed_loop_poles"]["axis1"])
    assert poles.shape == (5, 2) and poles[:, 0].max() < 0
    text = runner.invoke(app, ["model", "-c", str(IN6)]).stdout
    assert "  x_dot   -1.8791" in text.replace("     x_dot", "  x_dot")
    header = next(ln for ln in text.splitlines() if ln.strip().startswith("x ") and "gamma_dot" in ln)
    assert header.split() == ["x", "x_dot", "beta", "beta_dot", "y", "y_dot", "gamma", "gamma_dot"]
    assert "T_beta   T_gamma" in text and "closed-loop poles axis1" in text
    sm = json.loads(runner.invoke(app, ["model", "-c", str(SM6), "--json"]).stdout)
    assert sm["controller"]["kind"] == "sliding_mode" and sm["controller"]["K1"] is None
    heavy = json.loads(runner.invoke(app, ["model", "--json", "--set", "m_b=0.3"]).stdout)
    assert heavy["params"]["m_b"] == 0.3


def test_model_bode_writes_a_png(tmp_path):
    res = runner.invoke(app, ["model", "-c", str(FF6), "--bode", str(tmp_path / "bode.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "bode.png").stat().st_size > 20_000


@pytest.mark.parametrize("delay", [0.0, 1.5])
def test_a_real_sigint_is_one_line_exit_130(tmp_path, delay):
    """SIGINT to a running ``simulate`` (right at start: option parsing and imports; later: the
    kernel warm-up, the run or the writing) ends with one line on stderr and status 130."""
    import signal
    import time

    script = ("import sys; sys.argv = ['ballplate', *sys.argv[1:]]; "
              "from ballplate_cli.cli import main; print('ready', flush=True); main()")
    p = subprocess.Popen([sys.executable, "-c", script, "simulate", str(FF6), "--out",
                          str(tmp_path / "o"), "--set", "duration=300"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                         preexec_fn=default_sigint)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("interrupted")


@pytest.mark.parametrize("argv, code, out", [
    (["--version"], 0, "ballplate "), (["show"], 2, "Missing argument"),
    (["simulate", "no_such_file.yaml"], 2, "no such file"),
])
def test_the_entry_point_exits_with_the_status_after_the_exit_handlers(argv, code, out, tmp_path):
    """main() leaves without the interpreter's module teardown, but only after the exit
    handlers have run and the output is flushed; a non-daemon thread still running is waited
    for (the interpreter's way)."""
    script = ("import atexit, sys, threading, time\n"
              "from ballplate_cli import cli\n"
              "atexit.register(lambda: print('exit handler ran', flush=True))\n"
              "def late():\n"
              "    time.sleep(0.3)\n"
              "    print('thread finished', flush=True)\n"
              "if sys.argv[1] == 'thread':\n"
              "    threading.Thread(target=late).start()\n"
              "sys.argv = ['ballplate', *sys.argv[2:]]\n"
              "print('unflushed output', end='')\n"
              "cli.main()\n")
    for mode in ("plain", "thread"):
        p = subprocess.run([sys.executable, "-c", script, mode, *argv], capture_output=True,
                           text=True, cwd=tmp_path, timeout=120)
        assert p.returncode == code, (mode, p.stdout, p.stderr)
        assert out in p.stdout + p.stderr and "unflushed output" in p.stdout
        assert "exit handler ran" in p.stdout
        assert ("thread finished" in p.stdout) == (mode == "thread")
        assert "Traceback" not in p.stderr
