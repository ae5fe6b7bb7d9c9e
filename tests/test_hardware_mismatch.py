"""Model mismatch and per-run seeds: reproducible, independent, positive draws."""

from __future__ import annotations

import numpy as np
import pytest

from ballplate_cli.hardware.mismatch import MIN_FRACTION, RANDOMIZABLE, randomize_params, run_rng
from ballplate_cli.model.params import PlantParameters

P = PlantParameters()


def test_run_rng_is_reproducible_and_independent_across_seeds_runs_and_streams():
    a = run_rng(0, "quad-6s", "sensors").standard_normal(1000)
    np.testing.assert_array_equal(a, run_rng(0, "quad-6s", "sensors").standard_normal(1000))
    others = [run_rng(1, "quad-6s", "sensors"), run_rng(0, "quad-7s", "sensors"),
              run_rng(0, "quad-6s", "disturbances")]
    for g in others:
        b = g.standard_normal(1000)
        assert abs(np.corrcoef(a, b)[0, 1]) < 0.15
        assert not np.array_equal(a, b)
    with pytest.raises(ValueError, match="seed"):
        run_rng(-1, "x")


def test_randomize_is_seeded_and_statistically_right():
    rel = {"m_b": 0.1, "z_b": 0.05}
    draws = [randomize_params(P, rel, run_rng(7, f"run-{i}", "randomize")) for i in range(2000)]
    again = randomize_params(P, rel, run_rng(7, "run-0", "randomize"))
    assert again == draws[0]
    m = np.array([d.m_b for d in draws]) / P.m_b - 1
    z = np.array([d.z_b for d in draws]) / P.z_b - 1
    assert m.std() == pytest.approx(0.1, rel=0.06) and abs(m.mean()) < 0.01
    assert z.std() == pytest.approx(0.05, rel=0.06) and abs(z.mean()) < 0.005
    assert abs(np.corrcoef(m, z)[0, 1]) < 0.1
    for d in draws:  # untouched parameters stay nominal
        assert (d.r_b, d.m_p, d.I_p, d.g, d.torque_max) == (P.r_b, P.m_p, P.I_p, P.g, P.torque_max)


def test_draws_do_not_depend_on_the_dicts_order():
    a = randomize_params(P, {"m_b": 0.1, "z_b": 0.05}, run_rng(1, "r"))
    b = randomize_params(P, {"z_b": 0.05, "m_b": 0.1}, run_rng(1, "r"))
    assert a == b


def test_large_perturbations_stay_positive_and_i_pzz_uses_its_resolved_value():
    draws = [randomize_params(P, {"m_p": 3.0, "I_pzz": 0.1}, run_rng(0, str(i))) for i in range(300)]
    mp = np.array([d.m_p for d in draws])
    assert mp.min() == pytest.approx(MIN_FRACTION * P.m_p)  # clipped at 10 % of nominal
    assert (mp > 0).all()
    ipzz = np.array([d.I_pzz for d in draws])
    assert abs(np.median(ipzz) / (2 * P.I_p) - 1) < 0.03


def test_unknown_or_bad_names_are_refused():
    with pytest.raises(ValueError, match="allowed: " + ", ".join(RANDOMIZABLE[:2])):
        randomize_params(P, {"mass": 0.1}, run_rng(0, "r"))
    with pytest.raises(ValueError, match="m_b"):
        randomize_params(P, {"m_b": -0.1}, run_rng(0, "r"))
