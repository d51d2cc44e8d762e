"""Bad input -> DrumflowError with a one-line message naming the variable and the fault."""

from dataclasses import replace

import numpy as np
import pytest

from drumflow.closure import closure
from drumflow.types import DrumflowError

from .manufactured import exp_layer_fields


@pytest.fixture(scope="module")
def good():
    return exp_layer_fields(with_snapshot=False)


def _raises(f, pattern, **kw):
    with pytest.raises(DrumflowError, match=pattern) as ei:
        closure(f, solve_2d=False, **kw)
    msg = str(ei.value)
    assert "\n" not in msg and len(msg) < 300
    return msg


def test_all_nan_T(good):
    _raises(replace(good, T=np.full_like(good.T, np.nan)), r"Fields\.T: all values are NaN")


def test_psi_without_positive_values(good):
    _raises(replace(good, psi=-np.abs(good.psi)), r"Fields\.psi: no positive values")


def test_too_few_cells_for_the_eos_fit_says_how_many(good):
    msg = _raises(good, r"EOS fit: \d+ cells pass the exclusion", eos_exclude={"wall_d": 18.0})
    assert "need at least 10" in msg


def test_too_few_psi_bins_says_how_many(good):
    # psi takes only 3 distinct positive values -> 3 non-empty bins < 5
    psi = np.where(np.isfinite(good.psi), np.round(np.clip(good.psi, 1, 3)), np.nan)
    msg = _raises(replace(good, psi=psi), r"F: only 3 usable psi bins")
    assert "at least 5" in msg


def test_shape_mismatch(good):
    _raises(replace(good, nu=good.nu[:-1]), r"Fields\.nu: shape")


def test_negative_K_is_refused(good):
    Z = np.broadcast_to(good.z[:, None], good.T.shape)
    nu_up = 0.824 * (1 - good.T / (np.minimum(Z, -0.5) * np.cos(np.deg2rad(good.theta_deg))))
    _raises(replace(good, nu=nu_up), r"K = -\S+ <= 0")


def test_bad_theta(good):
    _raises(replace(good, theta_deg=95.0), r"Fields\.theta_deg")


def test_bad_option(good):
    _raises(good, r"on_newton_failure", on_newton_failure="ignore")
