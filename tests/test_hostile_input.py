"""Hostile input: files and options that try to leak content or exhaust the machine.

Each case that could exhaust memory or hang runs the command line in a child process with a
memory cap (``RLIMIT_AS``) and a time limit; the others (a secret file, long values) run in
process. Each must end with one line on stderr, exit status 2, no traceback and nothing
written; messages never quote a file's secret content.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from cli_in_process import run_cli

ROOT = Path(__file__).resolve().parents[1]
SECRET = "root:$6$secretSALT$Zq8hashhashhash:20228:0:99999:7:::"
#: Address-space cap of a child [bytes]: room for the interpreter, numpy and pandas, far below
#: what an expanded anchor bomb or a read of /dev/zero would take.
MEMORY_CAP = 3 * 1024**3
TIMEOUT = 30


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("BALLPLATE_CACHE_DIR", str(tmp_path / "cache"))
    return subprocess.run([sys.executable, "-c", "from ballplate_cli.cli import main; main()",
                           *args], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT, preexec_fn=_cap_memory)


def refused(tmp_path: Path, *args: str, in_process: bool = False) -> str:
    """Run a command that must be refused; return its one error line. In a child process with
    a memory cap and a time limit, unless ``in_process`` (for inputs that cannot exhaust
    memory or hang, where the check is only the one-line refusal)."""
    out = tmp_path / "out"
    res = (run_cli(*args, "--out", str(out), cwd=tmp_path) if in_process
           else cli(tmp_path, *args, "--out", str(out)))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    assert not out.exists()
    return lines[0]


def test_a_shadow_file_as_config_or_path_is_refused_without_its_content(tmp_path):
    shadow = tmp_path / "shadow"
    shadow.write_text(SECRET + "\n" + SECRET.replace("root", "daemon") + "\n")
    line = refused(tmp_path, "simulate", str(shadow), in_process=True)
    assert "secret" not in line and str(shadow) in line
    cfg = tmp_path / "p.yaml"
    cfg.write_text(f"setpoint: {{kind: path, file: {shadow}, period: 6}}\n")
    line = refused(tmp_path, "simulate", str(cfg), in_process=True)
    assert "secret" not in line and "setpoint.file" in line
    bad_row = tmp_path / "row.csv"  # a header the path reader accepts, then the secret
    bad_row.write_text(f"x,y\n0.1,{SECRET}\n")
    cfg.write_text(f"setpoint: {{kind: path, file: {bad_row}, period: 6}}\n")
    line = refused(tmp_path, "simulate", str(cfg), in_process=True)
    assert "secret" not in line and "column y" in line and "row 1" in line


def test_long_values_are_quoted_short(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"plant: {{model: '{SECRET * 50}'}}\n")
    line = refused(tmp_path, "simulate", str(cfg), in_process=True)
    assert "plant.model" in line and SECRET[:41] not in line and len(line) < 300


def _laughs(levels: int = 9) -> str:
    rows = ['  - &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        rows.append(f"  - &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]")
    return "disturbances:\n" + "\n".join(rows) + "\n"


@pytest.mark.parametrize("case", ["laughs", "big", "deep", "longint"])
def test_yaml_bombs_are_refused_in_seconds(tmp_path, case):
    text = {
        "laughs": _laughs(),
        "big": "disturbances: [" + ",".join(["0"] * 600_000) + "]\n",  # 1.2 MB
        "deep": "disturbances: " + "[" * 100_000 + "\n",
        "longint": "seed: " + "1" * 5000 + "\n",
    }[case]
    cfg = tmp_path / "bomb.yaml"
    cfg.write_text(text)
    line = refused(tmp_path, "simulate", str(cfg))
    expect = {"laughs": "more than 20000 values", "big": "bytes", "deep": "nested",
              "longint": "too long"}[case]
    assert expect in line and str(cfg) in line, line
    study = tmp_path / "study.yaml"
    study.write_text(text.replace("disturbances:", "name:"))
    line = refused(tmp_path, "study", str(study))
    assert expect in line and str(study) in line, line


def test_devices_and_fifos_are_refused(tmp_path):
    line = refused(tmp_path, "simulate", "/dev/zero")
    assert "not a regular file" in line
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert "not a regular file" in refused(tmp_path, "simulate", str(fifo))
    cfg = tmp_path / "p.yaml"
    for target in ("/dev/zero", str(fifo)):
        cfg.write_text(f"setpoint: {{kind: path, file: {target}, period: 6}}\n")
        assert "not a regular file" in refused(tmp_path, "simulate", str(cfg))


def test_huge_sweeps_are_refused_before_they_are_expanded(tmp_path):
    cfg = tmp_path / "g.yaml"
    cfg.write_text("name: g\n")
    values = ",".join(str(i) for i in range(1, 1001))
    line = refused(tmp_path, "sweep", str(cfg), "--periods", "3:10", "--grid", f"seed={values}",
                   "--grid", f"metrics.sample_rate={values}", "--dry-run")
    assert "--grid" in line and "limit of 100000 runs" in line
    line = refused(tmp_path, "sweep", str(cfg), "--periods", "3:10:1e-300", "--dry-run")
    assert "--periods" in line and "limit of 100000" in line
    study = tmp_path / "s.yaml"
    study.write_text("name: s\nperiods: '3:10:0.25'\ncontrollers: [integral]\n"
                     "curves: [{n: 2, d: 1}]\n"
                     f"grid: {{seed: [{values}], metrics.sample_rate: [{values}]}}\n")
    line = refused(tmp_path, "study", str(study))
    assert "'grid'" in line and "limit of 100000 runs" in line


@pytest.mark.parametrize("setting", [
    "plant.params.m_b=1e308", "plant.params.m_p=1e308", "plant.params.r_b=1e308",
    "plant.params.z_b=1e308", "plant.params.half_width=1e308", "controller.gains.R=1e308",
    "controller.gains.Q=[1e308, 1, 1, 1, 1]"])
def test_absurd_physical_values_are_refused_with_the_range(tmp_path, setting):
    """In process: nothing here needs a memory cap, only the one-line refusal."""
    from typer.testing import CliRunner

    from ballplate_cli.cli import app

    field = setting.split("=")[0]
    cfg = tmp_path / "g.yaml"
    cfg.write_text("name: g\n")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(cfg), "--periods", "6", "--set", setting,
                                   "--dry-run", "--out", str(out)])
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert field in lines[0] and "between" in lines[0], lines[0]
    assert "Traceback" not in res.stderr and not out.exists()


def test_limits_in_process():
    """The same limits without a child process (fast, for the details)."""
    from ballplate_cli.config.errors import short_repr
    from ballplate_cli.model.params import PlantParameters
    from ballplate_cli.sweep_engine.grid import MAX_RUNS, expand
    from ballplate_cli.sweep_engine.periods import parse_periods

    assert short_repr("x" * 10_000) == repr("x" * 40) + "..."
    nested: list = ["lol"] * 9
    for _ in range(30):  # 9**30 leaves if rendered in full
        nested = [nested] * 9
    assert len(short_repr(nested)) <= 60
    with pytest.raises(ValueError, match="exceed the limit"):
        expand({}, [("seed", list(range(MAX_RUNS))), ("metrics.sample_rate", [1, 2])])
    with pytest.raises(ValueError, match="exceed the limit"):
        parse_periods("3:10:1e-300")
    with pytest.raises(ValueError, match="between"):
        PlantParameters(m_b=1e308)
    PlantParameters(m_b=1e3, half_width=100.0)  # the bounds themselves are allowed


@pytest.mark.parametrize("setting, field, needle", [
    ("controller.mpc.step=1e-5", "controller.mpc.step", "GiB of memory"),
    ("controller.mpc.horizon=400", "controller.mpc.horizon", "<= 100"),
    ("controller.mpc.n_intervals=100000", "controller.mpc.n_intervals", "<= 2000"),
    ("controller.mpc.mismatch_draws=100000000", "controller.mpc.mismatch_draws", "<= 5000")])
def test_orbit_mpc_designs_that_would_not_end_are_refused(tmp_path, setting, field, needle):
    """The orbit MPC's design grows with its phases (T_r / step), its horizon (a (2N)^2 matrix a
    phase), the planned orbit's intervals and the drawn plants: a size that would take hours or
    tens of GiB is refused before anything runs (the step by the resource guard, which counts the
    controller's tables; the others by their bounds), in a child with the memory cap."""
    cfg = tmp_path / "mpc.yaml"
    cfg.write_text("controller: {kind: orbit_mpc, recovery: replan}\n"
                   "setpoint: {kind: rose, n: 2, d: 1, r: 0.15, period: 6}\n")
    line = refused(tmp_path, "simulate", str(cfg), "--set", setting)
    assert f": {field}: " in line and needle in line, line
