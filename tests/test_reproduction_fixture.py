"""The reproduced Chapter 4 and Appendix A tables, pinned run by run.

``fixtures/study_tables.csv`` holds every run of ``studies/chapter4.yaml`` (with its edge
refinement) and ``studies/appendix_a.yaml`` as produced before the engine reorganization (curve,
controller, period, status, failure time, normalized LSED). Any change of code must reproduce
every status, and every LSED within 1e-6 relative; a deliberate change of default updates the
fixture in its own commit. ``make test`` checks a deterministic eighth of the runs (every
controller and curve appears); ``make test-slow`` checks all 705.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ballplate_cli import run_config

FIXTURE = Path(__file__).parent / "fixtures" / "study_tables.csv"
LSED_RTOL = 1e-6


def _config(row) -> dict:
    # the base of both study files: coupled plant, per-kind tau, r = 0.15 m, defaults elsewhere
    return {
        "name": "fixture",
        "plant": {"model": "coupled"},
        "controller": {"kind": row["controller.kind"], "tau": None},
        "setpoint": {"kind": "rose", "r": 0.15, "n": int(row["setpoint.n"]), "d": int(row["setpoint.d"]),
                     "period": float(row["setpoint.period"])},
    }


def _check(rows: pd.DataFrame) -> None:
    bad = []
    for _, row in rows.iterrows():
        got = run_config(_config(row))
        key = (row["study"], row["setpoint.n"], row["setpoint.d"], row["controller.kind"], row["setpoint.period"])
        if got["status"] != row["status"]:
            bad.append(f"{key}: status {got['status']} != {row['status']}")
            continue
        if row["status"] == "stable":
            ref = float(row["lsed_normalized"])
            if not abs(got["lsed_normalized"] - ref) <= LSED_RTOL * abs(ref):
                bad.append(f"{key}: lsed {got['lsed_normalized']!r} != {ref!r}")
        else:
            ft = float(row["failure_time"])
            if not np.isclose(got["failure_time"], ft, rtol=1e-6, atol=1e-9):
                bad.append(f"{key}: failure_time {got['failure_time']!r} != {ft!r}")
    assert not bad, f"{len(bad)} of {len(rows)} runs moved:\n" + "\n".join(bad[:20])


def _table() -> pd.DataFrame:
    return pd.read_csv(FIXTURE)


def test_fixture_is_complete():
    df = _table()
    assert len(df) == 705
    assert set(df["controller.kind"]) == {"integral", "sliding_mode", "feedforward"}
    assert {(n, d) for n, d in zip(df["setpoint.n"], df["setpoint.d"])} == {
        (2, 1), (1, 2), (3, 1), (1, 1), (1, 3), (2, 3), (3, 5)}


def test_reproduces_a_sample_of_the_study_tables():
    df = _table()
    _check(df.iloc[::8])


@pytest.mark.slow
def test_reproduces_every_run_of_the_study_tables():
    _check(_table())
