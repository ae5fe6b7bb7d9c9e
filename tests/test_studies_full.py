"""The full Chapter 4 study end to end (slow: ``make test-slow``; CI runs the smoke study instead).

Pins what our model says about the thesis's claims, so a change in physics that flips a verdict
is noticed. With the edges refined at 0.02 s the trifolium's non-monotone sliding-mode stability
appears (stable at 3.56-3.58 s, unstable at 3.60-3.74 s); the quadrifolium integral controller
stays stable down to about 4.6 s, faster than the thesis's ~5.25 s, so that claim is "partly".
These are findings, not bugs to tune away.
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
    assert "disagree" not in verdicts.values()
    partly = [c for c, v in verdicts.items() if v == "partly"]
    assert len(partly) == 1 and partly[0].startswith("Quadrifolium: integral and sliding mode")
    tri = [c for c in verdicts if c.startswith("Trifolium: sliding-mode stability")]
    assert verdicts[tri[0]] == "agree"
    summary = pd.read_csv(tmp_path / "summary.csv")
    q = summary[(summary["n"] == 2) & (summary["d"] == 1)].set_index("controller")
    assert 3.5 <= q.loc["feedforward", "stable_edge"] <= 3.75
    assert 4.5 <= q.loc["integral", "stable_edge"] <= 4.75
    assert 5.5 <= q.loc["sliding_mode", "stable_edge"] <= 6.0
