"""Globalised solver of the 2D closure problem  Laplacian psi = S(psi, x, z)  on the cell grid.

Pseudo-transient continuation (Kelley & Keyes 1998): the steady state of
    d psi / d t = R(psi) = L psi + b - S(psi)
is approached by implicit Euler steps  (I/dt - J) delta = R(psi),  J = L - diag(dS/dpsi),
with the switched-evolution-relaxation rule dt <- dt * |R_old| / |R_new| (capped at dt_max), so
the first steps follow the pseudo-time dynamics (robust far from the answer) and the last ones
are Newton steps (dt -> infinity: quadratic convergence).  A step that makes the residual grow by
more than a factor ``max_growth`` or gives non-finite values is rejected and dt quartered.

L is the 5-point Laplacian of :func:`laplacian_system` on square cells of side h (second order;
Dirichlet values at every non-unknown neighbour).  The start is the harmonic field of the boundary values
(Laplacian psi = 0 with the same Dirichlet values), so nothing of a measured field inside the
domain enters the solve.

Converged when  RMS(R) <= tol * max(RMS(L psi + b), RMS(S))  (the residual relative to the terms
it balances).  Not converged, with the reason:
the step budget ran out; dt fell below dt_min (no admissible step: the pseudo-time dynamics run
away, as when the problem has no steady solution); or the iterate became non-finite.  On failure
the smallest eigenvalue of -J at the last iterate is reported when it is not positive (the
linearised problem is then not stable there).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from drumflow.types import DrumflowError

__all__ = ["PTCSolution", "harmonic_start", "laplacian_system", "solve_psi_ptc"]


@dataclass
class PTCSolution:
    """psi : (nz, nx) last iterate (Dirichlet cells keep their values); converged; reason (one line);
    iterations (accepted steps); rejected (steps rejected); residual_rms (absolute),
    residual_rel (scaled as in the module docstring); history: residual_rel after each accepted
    step (the start first); dt: pseudo-time step of each accepted step; min_eig: smallest
    eigenvalue of -J at the last iterate when it was computed (failure), else NaN."""

    psi: np.ndarray
    converged: bool
    reason: str
    iterations: int
    rejected: int
    residual_rms: float
    residual_rel: float
    history: list = field(default_factory=list)
    dt: list = field(default_factory=list)
    min_eig: float = float("nan")


def laplacian_system(unknown: np.ndarray, values: np.ndarray, h: float):
    """5-point Laplacian restricted to the unknown cells.

    Returns (L, b, idx): sparse L (n x n) and vector b with
    Laplacian(psi)[unknown] = L @ psi[unknown] + b, b from the Dirichlet neighbours
    in ``values``; idx = flat indices of the unknowns.
    """
    unknown = np.asarray(unknown, bool)
    nz, nx = unknown.shape
    idx = np.flatnonzero(unknown)
    n = idx.size
    num = -np.ones(nz * nx, dtype=np.int64)
    num[idx] = np.arange(n)
    iz, ix = np.unravel_index(idx, unknown.shape)
    rows = [np.arange(n)]
    cols = [np.arange(n)]
    data = [np.full(n, -4.0 / h**2)]
    b = np.zeros(n)
    vflat = np.asarray(values, float).ravel()
    for dz, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        jz, jx = iz + dz, ix + dx
        inside = (jz >= 0) & (jz < nz) & (jx >= 0) & (jx < nx)
        if not inside.all():
            raise DrumflowError("2D solver: an unknown cell lies on the grid edge; "
                                "pad the grid with boundary cells")
        nb = jz * nx + jx
        m = num[nb]
        isu = m >= 0
        rows.append(np.arange(n)[isu])
        cols.append(m[isu])
        data.append(np.full(isu.sum(), 1.0 / h**2))
        bv = vflat[nb[~isu]]
        if not np.all(np.isfinite(bv)):
            raise DrumflowError("2D solver: a boundary neighbour of an unknown cell has no finite psi value")
        np.add.at(b, np.flatnonzero(~isu), bv / h**2)
    L = sp.csc_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return L, b, idx


def harmonic_start(values: np.ndarray, unknown: np.ndarray, h: float) -> np.ndarray:
    """The field equal to ``values`` off the unknown cells and harmonic (Laplacian = 0) on them."""
    L, b, idx = laplacian_system(unknown, values, h)
    out = np.array(values, float, copy=True)
    flat = out.ravel()
    flat[idx] = splu(L.tocsc()).solve(-b)
    return flat.reshape(out.shape)


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if np.size(a) else 0.0


def _min_eig(J) -> float:
    """Smallest eigenvalue of the symmetric -J (shift-invert about 0); NaN if it cannot be found."""
    from scipy.sparse.linalg import eigsh

    try:
        vals = eigsh((-J).tocsc(), k=1, sigma=0.0, which="LM", return_eigenvectors=False, maxiter=2000)
        return float(vals[0])
    except Exception:  # ARPACK non-convergence or a singular shift: no diagnosis
        return float("nan")


def solve_psi_ptc(
    values: np.ndarray,
    unknown: np.ndarray,
    h: float,
    source: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    *,
    start: np.ndarray | None = None,
    tol: float = 1e-8,
    max_iter: int = 200,
    dt0: float | None = None,
    dt_max: float = 1e12,
    max_growth: float = 2.0,
) -> PTCSolution:
    """Solve Laplacian psi = S(psi) on the ``unknown`` cells by pseudo-transient continuation.

    values  : (nz, nx) Dirichlet values (read at the non-unknown neighbours of unknown cells)
    unknown : (nz, nx) bool mask of the cells solved for (none on the grid edge)
    h       : cell side
    source  : S(psi_u) -> (S, dS/dpsi) over the unknowns in flat (C) order
    start   : (nz, nx) start field at the unknowns; None = harmonic field of ``values``
    dt0     : first pseudo-time step; None = h^2 (the explicit stability limit of L is h^2/4)
    Never raises for non-convergence: see ``converged`` and ``reason``.
    """
    unknown = np.asarray(unknown, bool)
    L, b, idx = laplacian_system(unknown, values, h)
    L = L.tocsc()
    n = idx.size
    if start is None:
        u = splu(L).solve(-b) if n else np.zeros(0)
    else:
        u = np.asarray(start, float).ravel()[idx].copy()
    if not np.all(np.isfinite(u)):
        raise DrumflowError("2D solver: the start field has non-finite values at unknown cells")
    eye = sp.identity(n, format="csc")

    def resid(u):
        with np.errstate(over="ignore", invalid="ignore"):
            S, dS = source(u)
            Lu = L @ u + b
            r = Lu - S
        scale = max(_rms(Lu), _rms(S), 1e-300)
        return r, np.asarray(dS, float), _rms(r), scale

    r, dS, rn, scale = resid(u)
    if not np.isfinite(rn):
        raise DrumflowError("2D solver: the source S(psi) is not finite at the start field")
    dt = float(dt0) if dt0 is not None else float(h) ** 2
    dt_min = dt * 1e-10
    history, dts = [rn / scale], []
    it = rejected = 0
    reason = ""
    converged = rn <= tol * scale
    while not converged:
        if it >= max_iter:
            reason = (f"not converged: relative residual {rn / scale:.3g} > tol {tol:g} after {it} steps "
                      f"({rejected} rejected)")
            break
        J = L - sp.diags(dS)
        try:
            step = splu((eye / dt - J).tocsc()).solve(r)
        except RuntimeError:  # singular: shrink the step (I/dt dominates)
            step = None
        u_new = u + step if step is not None else None
        ok = False
        if u_new is not None and np.all(np.isfinite(u_new)):
            r_new, dS_new, rn_new, scale_new = resid(u_new)
            ok = np.isfinite(rn_new) and np.all(np.isfinite(dS_new)) and rn_new <= max_growth * rn
        if not ok:
            rejected += 1
            dt *= 0.25
            if dt < dt_min:
                reason = (f"no admissible step: the pseudo-time step fell below {dt_min:.3g} after {it} steps "
                          f"(relative residual {rn / scale:.3g}); the pseudo-time dynamics run away, "
                          "so no stable steady solution was found")
                break
            continue
        dt = min(dt * rn / max(rn_new, 1e-300), dt_max)
        u, r, dS, rn, scale = u_new, r_new, dS_new, rn_new, scale_new
        it += 1
        history.append(rn / scale)
        dts.append(dt)
        converged = rn <= tol * scale
    min_eig = float("nan")
    if converged:
        reason = f"converged: relative residual {rn / scale:.3g} <= tol {tol:g} after {it} steps"
    elif n and n <= 200000:
        min_eig = _min_eig(L - sp.diags(dS))
        if np.isfinite(min_eig) and min_eig <= 0:
            reason += (f"; at the last iterate -J has eigenvalue {min_eig:.3g} <= 0 (dS/dpsi outweighs the "
                       "Laplacian: the linearised problem is not stable)")
    full = np.array(values, float, copy=True).ravel()
    full[idx] = u
    return PTCSolution(psi=full.reshape(np.shape(values)), converged=bool(converged), reason=reason,
                       iterations=it, rejected=rejected, residual_rms=float(rn),
                       residual_rel=float(rn / scale) if np.isfinite(rn) else float("nan"),
                       history=history, dt=dts, min_eig=min_eig)
