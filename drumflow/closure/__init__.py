"""drumflow.closure: equation of state, F(psi), G(psi), collapse quality and consistency (docs/method.md, "Closure and consistency").

Public entry point :func:`closure` (Fields -> ClosureResult), plus the pieces it
is built from, usable on their own: :func:`fit_eos`, :class:`PsiSpline` (the F'
smoother), :func:`solve_psi_newton` (the 2D Newton solver), the 1D profiles
(:func:`psi_flowing_1d`, :func:`psi_static_1d_ivp`, :func:`psi_static_1d_bvp`)
and :func:`collapse_scatter` (scatter against statistics).  The methods, and the
correction of the paper's eq. (integrgas), are written out in METHODS.md beside this file.
"""

from .binning import BinStats, PsiSpline, bin_stats, gcv_lambda, interp_bins, log_edges, weighted_r2
from .core import ClosureWarning, closure
from .eos import EOSExclusion, EOSFit, eos_mask, fit_eos, wall_distance
from .newton import NewtonConvergenceError, NewtonSolution, laplacian_system, solve_psi_newton
from .profiles import (
    flowing_constants,
    psi_flowing_1d,
    psi_flowing_1d_as_printed,
    psi_static_1d_bvp,
    psi_static_1d_ivp,
)
from .scatter import collapse_scatter

__all__ = [
    "closure",
    "ClosureWarning",
    "collapse_scatter",
    "EOSExclusion",
    "EOSFit",
    "fit_eos",
    "eos_mask",
    "wall_distance",
    "BinStats",
    "PsiSpline",
    "gcv_lambda",
    "bin_stats",
    "interp_bins",
    "log_edges",
    "weighted_r2",
    "NewtonConvergenceError",
    "NewtonSolution",
    "laplacian_system",
    "solve_psi_newton",
    "flowing_constants",
    "psi_flowing_1d",
    "psi_flowing_1d_as_printed",
    "psi_static_1d_ivp",
    "psi_static_1d_bvp",
]
