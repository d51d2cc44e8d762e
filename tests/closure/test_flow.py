"""Closure step "flow": flowing-layer thickness and surface speed against an analytic profile."""

import math

import numpy as np
import pytest

from drumflow.closure.flow import flow_step
from drumflow.types import DrumflowError

from .manufactured import exp_layer_fields


@pytest.mark.parametrize("flip_z", [False, True])
def test_thickness_and_surface_speed_of_an_exponential_layer(flip_z):
    """Analytic: v_x = V exp(z / lam) crosses the threshold at z = lam log(thr / V); linear
    interpolation between cell centres h = 1 apart errs by at most h^2 |v''| / (8 |v'|) = h^2 / (8 lam)
    in z.  The fastest central cell is the top one, z = -h/2: v = V exp(-h / (2 lam))."""
    V, lam, thr = 2.5, 2.5, 0.2
    f = exp_layer_fields(V=V, lam=lam, threshold=thr, flip_z=flip_z, with_snapshot=False)
    out = flow_step(f)
    assert out.flowing_thickness_d == pytest.approx(lam * math.log(V / thr), abs=1.0 / (8 * lam))
    assert out.max_surface_speed == pytest.approx(V * math.exp(-0.5 / lam), rel=1e-12)
    flowing = (f.vx > thr) & (f.count > 0)
    w = np.where(flowing, f.count, 0.0)
    assert out.mean_T_flowing == pytest.approx(np.nansum(f.T * w) / w.sum(), rel=1e-12)
    assert out.flowing_fraction == pytest.approx(w.sum() / f.count.sum(), rel=1e-12)


def test_a_higher_threshold_gives_a_thinner_layer():
    f = exp_layer_fields(with_snapshot=False)
    assert flow_step(f, threshold=0.5).flowing_thickness_d < flow_step(f, threshold=0.2).flowing_thickness_d


def test_too_few_samples_is_a_one_line_error():
    f = exp_layer_fields(count=5, with_snapshot=False)
    with pytest.raises(DrumflowError, match="no cell has 20 samples"):
        flow_step(f)
