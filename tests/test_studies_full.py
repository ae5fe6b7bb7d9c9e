"""The full Chapter 4 study end to end (slow: ``make test-slow``; CI runs the smoke study instead).

Pins what our model says about the thesis's claims, so a change in physics that flips a verdict
is noticed. The one claim we disagree with (trifolium sliding-mode stability not monotone in T_r)
is pinned too: it is a finding, not a bug to tune away.
"""

import pandas as pd
import pytest
from typer.testing import CliRunner

from ballplate_cli.cli import app

pytestmark = pytest.mark.slow


def test_chapter4_study_reproduces_the_claims(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    res = CliRunner().invoke(app, ["study", str(root / "studies" / "chapter4.yaml"), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    claims = pd.read_csv(tmp_path / "claims.csv")
    verdicts = dict(zip(claims["claim"], claims["verdict"]))
    disagree = [c for c, v in verdicts.items() if v == "disagree"]
    assert len(disagree) == 1 and disagree[0].startswith("Trifolium: sliding-mode stability")
    assert sum(v == "agree" for v in verdicts.values()) == len(verdicts) - 1
    summary = pd.read_csv(tmp_path / "summary.csv")
    q = summary[(summary["n"] == 2) & (summary["d"] == 1)].set_index("controller")
    assert q.loc["feedforward", "stable_edge"] == 3.75
    assert 4.5 <= q.loc["integral", "stable_edge"] <= 5.25
    assert 5.25 <= q.loc["sliding_mode", "stable_edge"] <= 6.0
