"""drumflow.stats.flow_laws against exact answers: a discharge that follows the 2D Beverloo law
exactly gives back its C and k; counts that grow linearly give their rate with zero error; a
profile v_s - A (h - z)^(3/2) gives back v_s, A and the exponent 3/2."""

from __future__ import annotations

import numpy as np
import pytest

from drumflow.stats.flow_laws import discharge_rate, fit_bagnold, fit_beverloo
from drumflow.types import DrumflowError


def test_beverloo_fit_recovers_an_exact_law_and_brackets_a_noisy_one():
    D = np.array([5.0, 6.0, 7.0, 8.0, 10.0])
    q = 0.62 * (D - 1.4) ** 1.5
    fit = fit_beverloo(D, q)
    assert fit.C == pytest.approx(0.62, rel=1e-10)
    assert fit.k == pytest.approx(1.4, rel=1e-10)
    assert fit.residual < 1e-10
    rng = np.random.default_rng(3)
    noisy = q * (1 + 0.01 * rng.standard_normal(D.size))
    fit = fit_beverloo(D, noisy, 0.01 * q)
    assert fit.C_interval[0] < 0.62 < fit.C_interval[1]
    assert fit.k_interval[0] < 1.4 < fit.k_interval[1]
    with pytest.raises(DrumflowError, match="at least 3 outlets"):
        fit_beverloo(D[:2], q[:2])


def test_discharge_rate_of_linear_counts_is_exact_and_steady():
    counts = 350.0 * 0.04 * np.arange(101)
    rate, err, drift = discharge_rate(counts, 0.04)
    assert rate == pytest.approx(350.0, rel=1e-12)
    assert err == pytest.approx(0.0, abs=1e-9)
    assert drift == pytest.approx(0.0, abs=1e-12)


def test_bagnold_fit_recovers_the_three_halves_profile():
    h = 20.0
    z = np.arange(0.5, 20.0, 1.0)
    vx = 9.0 - 0.1 * (h - z) ** 1.5
    fit = fit_bagnold(z, vx, h)
    assert fit.surface_speed == pytest.approx(9.0, rel=1e-10)
    assert fit.amplitude == pytest.approx(0.1, rel=1e-10)
    assert fit.exponent == pytest.approx(1.5, rel=1e-8)
    assert fit.residual < 1e-10
