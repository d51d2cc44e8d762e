"""The smooth representations of F and G: derivatives against finite differences (inside and beyond
the fitted range, where the solver may wander), continuity at the ends, the shape constraint, and the
limits of the joined per-phase forms."""

import numpy as np
import pytest

from drumflow.closure import LogSpline, PhaseForms, PsiSpline, logistic_phase_fit
from drumflow.types import DrumflowError

P = np.geomspace(1e-3, 5.0, 40)
F_TRUE = 0.002 + 0.03 * P**2 / (0.3 + P)


def _fd_check(curve, psi):
    """curve(psi, 1) and curve(psi, 2) against central differences of curve(psi, 0), curve(psi, 1)."""
    e = 1e-6 * np.maximum(np.abs(psi), 1e-3)
    d1 = (curve(psi + e) - curve(psi - e)) / (2 * e)
    d2 = (curve(psi + e, 1) - curve(psi - e, 1)) / (2 * e)
    scale1 = np.max(np.abs(curve(psi, 1))) + 1e-12
    scale2 = np.max(np.abs(curve(psi, 2))) + 1e-12
    assert np.allclose(curve(psi, 1), d1, rtol=1e-4, atol=1e-5 * scale1)
    assert np.allclose(curve(psi, 2), d2, rtol=1e-3, atol=1e-4 * scale2)


@pytest.mark.parametrize("space", ["log", "linear"])
def test_logspline_derivatives_and_c2_ends(space):
    rng = np.random.default_rng(0)
    y = F_TRUE * (1 + 0.01 * rng.standard_normal(P.size))
    s = LogSpline(P, y, 1 / (0.01 * F_TRUE) ** 2, space=space, monotone=True)
    inside = np.geomspace(1.5e-3, 4.0, 50)
    outside = np.r_[-0.01, 0.0, 2e-4, 6.0, 9.0]
    _fd_check(s, inside)
    _fd_check(s, outside)
    for p0 in (s.p_lo, s.p_hi):  # value, slope and curvature continuous at the ends
        a, b = p0 * (1 - 1e-9), p0 * (1 + 1e-9)
        for nu in (0, 1, 2):
            assert s(np.array([a]), nu)[0] == pytest.approx(s(np.array([b]), nu)[0], rel=1e-5, abs=1e-9)
    assert np.all(np.diff(s(np.geomspace(P[0], P[-1], 400))) >= -1e-15)  # nondecreasing
    assert np.max(np.abs(s(P) / F_TRUE - 1)) < 0.03


def test_logspline_log_space_needs_positive_bins():
    with pytest.raises(DrumflowError, match="only 0 usable psi bins.*significantly > 0"):
        LogSpline(P, -F_TRUE, np.full(P.size, 1e8), space="log")
    s = LogSpline(P, F_TRUE - 0.01, np.full(P.size, 1e8), space="auto")  # some bins negative
    assert s.space == "linear"


def test_phase_forms_limits_and_derivatives():
    pf = PhaseForms((0.001, 0.0, 0.05), (0.02, 0.01), psi_j=0.5, delta=0.3)
    _fd_check(pf, np.r_[np.geomspace(1e-3, 5, 50), -1e-3])
    lo, hi = np.array([1e-4]), np.array([50.0])
    assert pf(lo)[0] == pytest.approx(0.001 + 0.05 * 1e-8, rel=1e-9)  # static form far below psi_j
    assert pf(hi)[0] == pytest.approx(0.02 + 0.5, rel=1e-9)  # flowing form far above
    assert np.isfinite(pf(np.array([0.0]), 2)).all()


def test_logistic_fit_recovers_the_join():
    rng = np.random.default_rng(1)
    psi = np.geomspace(1e-3, 10, 4000)
    p = 0.5 * (1 + np.tanh(np.log(psi / 0.7) / 0.4))
    flowing = (rng.uniform(size=psi.size) < p).astype(float)
    psi_j, delta = logistic_phase_fit(psi, flowing, np.ones(psi.size))
    assert psi_j == pytest.approx(0.7, rel=0.1) and delta == pytest.approx(0.4, rel=0.15)
    with pytest.raises(DrumflowError, match="all flowing or all static"):
        logistic_phase_fit(psi, np.ones(psi.size), np.ones(psi.size))


def test_psi_spline_is_c2_through_its_ends():
    """The smoothing spline in psi (the reported representation) continues linearly: natural ends
    (F'' = 0 there), so its second derivative is continuous for the solver too."""
    s = PsiSpline(P, F_TRUE, np.ones(P.size))
    for inside in (s.p_lo * (1 + 1e-9), s.p_hi * (1 - 1e-9)):  # just inside each end
        assert abs(s(np.array([inside]), 2)[0]) < 1e-6 * np.max(np.abs(s(P, 2)))


def test_even_and_odd_splines_vanish_as_a_medium_at_rest():
    """parity="even" gives F'(0) = 0, parity="odd" G(0) = 0, the wall's conditions; they cover psi < 0."""
    G = 0.17 * P / (0.05 + P)
    f = PsiSpline(P, F_TRUE, np.ones(P.size), parity="even")
    g = PsiSpline(P, G, np.ones(P.size), parity="odd")
    zero = np.array([0.0])
    assert abs(f(zero, 1)[0]) < 1e-9 and abs(g(zero)[0]) < 1e-9
    q = np.array([0.3, 1.0])
    assert np.allclose(f(-q), f(q)) and np.allclose(g(-q), -g(q))
    assert np.max(np.abs(g(P) - G)) < 0.02 * G.max()


def test_continued_is_linear_for_F_and_constant_for_G_beyond_the_range():
    from drumflow.closure import Continued

    s = LogSpline(P, F_TRUE, 1 / (0.01 * F_TRUE) ** 2, space="log")
    F, G = Continued(s, 1), Continued(s, 0)
    out = np.array([1e-5, 20.0])
    ends = np.array([s.p_lo, s.p_hi])
    assert np.allclose(F(out, 1), s(ends, 1)) and np.all(F(out, 2) == 0)
    assert np.allclose(G(out), s(ends)) and np.all(G(out, 1) == 0)
    inside = np.geomspace(2e-3, 4.0, 9)
    assert np.array_equal(F(inside, 2), s(inside, 2))
