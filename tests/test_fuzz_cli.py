"""Property-based fuzzing of ``ballplate sweep`` over configs and ``--set`` values.

Random mutations of a valid config (wrong types, huge and tiny numbers, NaN and infinity,
unknown keys, deep nesting, unicode, empty sections, hostile names) and random ``--set``
overrides must each end in exit status 0 or 2 within seconds, never with a traceback, and
never write a file outside the output folder. The runs are real but short (rose period 1 s,
4 simulated seconds); ``BALLPLATE_MAX_STEPS`` is lowered so that a mutation asking for a long
run is rejected by the resource guard instead of running. ``make test`` runs a hundred
examples (three in four validation only, ``--dry-run``), ``make test-slow`` a few thousand
(half of them run).
"""

from __future__ import annotations

import copy
import math
import os
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from ballplate_cli.cli import app

runner = CliRunner()

BASE = {
    "name": "fuzz",
    "plant": {"model": "coupled"},
    "controller": {"kind": "feedforward", "tau": None},
    "setpoint": {"kind": "rose", "n": 2, "d": 1, "r": 0.15, "period": 1.0},
    "initial_state": {"x": 0.075, "y": 0.075},
    "integrator": {"method": "dopri5"},
    "metrics": {"sample_rate": 30.0},
}
PATHS = ["name", "plant", "plant.model", "plant.params.m_b", "plant.plate_edge", "controller",
         "controller.kind", "controller.tau", "controller.sample_rate", "controller.gains.R",
         "controller.sliding.lam", "setpoint", "setpoint.kind", "setpoint.n", "setpoint.d",
         "setpoint.r", "setpoint.period", "setpoint.x", "initial_state", "initial_state.x",
         "duration", "integrator.method", "integrator.dt", "integrator.max_step",
         "integrator.rtol", "metrics", "metrics.sample_rate", "metrics.discard_periods",
         "output", "output.dir", "bogus", "controller.bogus", "setpoint.period.deeper"]

NAMES = st.sampled_from(["../../../somewhere", "/etc/passwd", "..", ".", "a/b", "ünïcødé ☃",
                         "", " ", "x" * 300, "con", "-rf", "$HOME", "~", "a\\b"])
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 1e9, 1e-9, 2**63, -(2**63), 0.5, 3, 1e7]),
    st.integers(min_value=-10**20, max_value=10**20))
SCALARS = st.one_of(NUMBERS, st.booleans(), st.none(), st.text(max_size=20), NAMES,
                    st.sampled_from(["rk4", "euler", "dopri5", "integral", "sliding_mode",
                                     "rose", "step", "decoupled", "1e-9", "nan", "inf"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8)


def _set(cfg: dict, dotted: str, value) -> None:
    node = cfg
    *head, last = dotted.split(".")
    for key in head:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[last] = value


def _yaml_text(value) -> str:
    if isinstance(value, float) and math.isnan(value):
        return ".nan"
    if isinstance(value, float) and math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return yaml.safe_dump(value, default_flow_style=True, allow_unicode=True).strip() \
        .removesuffix("...").strip()


MUTATIONS = st.lists(st.tuples(st.sampled_from(PATHS), VALUES), max_size=4)
SETS = st.lists(st.one_of(
    st.tuples(st.sampled_from(PATHS), VALUES).map(lambda pv: f"{pv[0]}={_yaml_text(pv[1])}"),
    st.text(max_size=30)), max_size=3)


def _check(tmp_path: Path, mutations, sets, with_out: bool, monkeypatch, dry: bool) -> None:
    case = tmp_path / f"case{time.monotonic_ns()}"
    work = case / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    cfg = copy.deepcopy(BASE)
    for dotted, value in mutations:
        _set(cfg, dotted, value)
    path = work / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg, allow_unicode=True), encoding="utf-8")
    args = ["sweep", str(path), "--backend", "serial", "--periods", "1"]
    for s in sets:
        args += ["--set", s]
    out = work / "out"
    if with_out:
        args += ["--out", str(out)]
    if dry:
        args.append("--dry-run")
    t0 = time.monotonic()
    res = runner.invoke(app, args)
    elapsed = time.monotonic() - t0
    assert res.exit_code in (0, 2), (args, cfg, res.output, res.exception)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output, res.output
    assert elapsed < 30, (elapsed, args, cfg)
    written = {p for p in case.rglob("*") if p.is_file()} - {path}
    folder = out if with_out else work / "results"
    assert all(folder in p.parents for p in written), (written, cfg)
    assert not (dry and written), written
    if res.exit_code == 2:
        assert res.output.strip().count("\n") == 0 or res.output.count("error:") == 1, res.output


@pytest.fixture(autouse=True)
def _small_runs(monkeypatch):
    monkeypatch.setenv("BALLPLATE_MAX_STEPS", "20000")  # dt=1e-5 over 4 s would be 4e5 steps


COMMON = dict(deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])


#: Three examples in four validate only (``--dry-run``: every check, no run), one runs.
DRY = st.sampled_from([True, True, True, False])


@settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", "100")), **COMMON)
@given(mutations=MUTATIONS, sets=SETS, with_out=st.booleans(), dry=DRY)
def test_fuzz_sweep_ends_in_exit_0_or_2_and_writes_only_its_folder(tmp_path, monkeypatch,
                                                                   mutations, sets, with_out, dry):
    _check(tmp_path, mutations, sets, with_out, monkeypatch, dry)


@pytest.mark.slow
@settings(max_examples=3000, **dict(COMMON, derandomize=False))
@given(mutations=MUTATIONS, sets=SETS, with_out=st.booleans(), dry=st.booleans())
def test_fuzz_sweep_many_examples(tmp_path, monkeypatch, mutations, sets, with_out, dry):
    _check(tmp_path, mutations, sets, with_out, monkeypatch, dry)
