"""The reproduced Chapter 4 and Appendix A tables, pinned run by run.

``fixtures/study_tables.csv`` holds every run of ``studies/chapter4.yaml`` (with its edge
refinement) and ``studies/appendix_a.yaml`` as produced before the engine reorganization (curve,
controller, period, status, failure time, normalized LSED). ``make test`` checks a
deterministic eighth of the runs (every controller and curve appears); ``make test-slow``
checks all 705. A deliberate change of default updates the fixture in its own commit.

What is pinned is what the physics fixes, so the pin holds on any machine:

* every run's verdict (stable or not);
* the LSED of a stable run *away from a stability edge* (no run of the other verdict within
  :data:`EDGE_DISTANCE` of its period, for its curve and controller) to :data:`LSED_RTOL`.
  Rounding differences between machines (other BLAS code paths, other CPUs) move these by at
  most ~2e-10 relative; moving the ball mass by 0.1 % moves them by 3e-8 to 8e-5 (median 3e-6),
  which :func:`test_the_pin_catches_a_plant_parameter_moved_by_a_tenth_of_a_percent` checks;
* the LSED of a stable run near an edge to :data:`NEAR_EDGE_LSED_RTOL`: such a run amplifies
  rounding (an OpenBLAS code path alone moves one by 5e-4 relative);
* for a run that is not stable, the verdict and, away from an edge, its failure time loosely
  (:data:`FAILURE_TIME_RTOL`); not its failure mode (``diverged`` or ``off_plate``), which
  alternates from period to period even far from an edge and flips near one with rounding.
  Near an edge a failure time moves from 9.32 s to 10.26 s with the BLAS code path alone, and a
  violently unstable run far from one (failing within a second) moves by 5 %.
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ballplate_cli import run_config

FIXTURE = Path(__file__).parent / "fixtures" / "study_tables.csv"
#: A run is near a stability edge when a run of its curve and controller with the other verdict
#: lies within this many seconds of its period (one step of the studies' coarse period grid).
EDGE_DISTANCE = 0.25
LSED_RTOL = 1e-6
NEAR_EDGE_LSED_RTOL = 1e-2
FAILURE_TIME_RTOL = 0.1
GROUP = ["study", "setpoint.n", "setpoint.d", "controller.kind"]


def _config(row) -> dict:
    # the base of both study files: coupled plant, per-kind tau, r = 0.15 m, defaults elsewhere
    return {
        "name": "fixture",
        "plant": {"model": "coupled"},
        "controller": {"kind": row["controller.kind"], "tau": None},
        "setpoint": {"kind": "rose", "r": 0.15, "n": int(row["setpoint.n"]), "d": int(row["setpoint.d"]),
                     "period": float(row["setpoint.period"])},
    }


def _edge_distance(df: pd.DataFrame) -> pd.Series:
    """Per run: distance [s] from its period to the nearest period of its curve and controller
    whose run has the other verdict (inf when every run of the group has the same verdict)."""
    out = pd.Series(np.inf, index=df.index)
    for _, g in df.groupby(GROUP):
        p = g["setpoint.period"].to_numpy(float)
        stable = (g["status"] == "stable").to_numpy()
        for i, idx in enumerate(g.index):
            other = p[stable != stable[i]]
            if other.size:
                out[idx] = float(np.abs(other - p[i]).min())
    return out


def _moved(rows: pd.DataFrame, plant_params: dict | None = None) -> list[str]:
    """The runs of ``rows`` (with an ``edge_distance`` column) whose result moved beyond what
    the pin allows; ``plant_params`` overrides plant parameters of every run."""
    bad = []
    for _, row in rows.iterrows():
        cfg = _config(row)
        if plant_params:
            cfg["plant"]["params"] = dict(plant_params)
        got = run_config(cfg)
        key = tuple(row[GROUP]) + (row["setpoint.period"],)
        near = row["edge_distance"] <= EDGE_DISTANCE + 1e-9
        if (got["status"] == "stable") != (row["status"] == "stable"):
            bad.append(f"{key}: status {got['status']} != {row['status']}")
        elif row["status"] == "stable":
            ref, rtol = float(row["lsed_normalized"]), NEAR_EDGE_LSED_RTOL if near else LSED_RTOL
            if not abs(got["lsed_normalized"] - ref) <= rtol * abs(ref):
                bad.append(f"{key}: lsed {got['lsed_normalized']!r} != {ref!r} (rtol {rtol:g}"
                           f"{', near an edge' if near else ''})")
        elif not near:
            ft = float(row["failure_time"])
            if not np.isclose(got["failure_time"], ft, rtol=FAILURE_TIME_RTOL, atol=0.0):
                bad.append(f"{key}: failure_time {got['failure_time']!r} != {ft!r}")
        elif not 0.0 < got["failure_time"] <= float(cfg.get("duration") or np.inf):
            bad.append(f"{key}: failure_time {got['failure_time']!r} is not a time in the run")
    return bad


def _check(rows: pd.DataFrame) -> None:
    bad = _moved(rows)
    assert not bad, f"{len(bad)} of {len(rows)} runs moved:\n" + "\n".join(bad[:20])


def _table() -> pd.DataFrame:
    df = pd.read_csv(FIXTURE)
    return df.assign(edge_distance=_edge_distance(df))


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


def test_the_pin_catches_a_plant_parameter_moved_by_a_tenth_of_a_percent():
    """The tolerances still see a model change: the ball mass 0.1 % heavier moves the LSED of
    the sample's stable runs away from an edge beyond :data:`LSED_RTOL`."""
    from ballplate_cli.model.params import PlantParameters

    df = _table().iloc[::8]
    far = df[(df["status"] == "stable") & (df["edge_distance"] > EDGE_DISTANCE)].iloc[::4]
    assert len(far) >= 10
    bad = _moved(far, {"m_b": PlantParameters().m_b * 1.001})
    assert len(bad) >= len(far) // 4, bad
