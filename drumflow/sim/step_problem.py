"""One solver step's contact problem, rebuilt from a cached flowing state with the solver's own kernels.

Public, for studying and timing the contact solver (NLGS) outside it: studies/criterion_trace.py,
sweep_order_study.py, warm_start_study.py and benchmarks/step_phases.py, sweep_kernel.py,
packet_sweep.py, domain_balance.py, interface_claim.py sweep one step's problem built here.  The
state is an ``.npz`` cached by benchmarks/bench_sim.py: the arrays and attributes of
:meth:`drumflow.sim.Simulation.checkpoint`.  It is in the package, not beside the
scripts, because it calls the solver's private kernels (``_detect``, ``_nlgs``, the solver's packing):
it must change with them, in the same source tree, so that a benchmark run with ``PYTHONPATH`` on
another tree rebuilds the step with that tree's kernels, and a change of their signatures fails the
test suite (tests/test_scripts_smoke.py runs the scripts).  The arrays it returns are the kernels'
own, so what they hold may change with the solver; the functions' names and arguments are kept.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np

from . import _accelerate, _detect, _nlgs, _packets
from .run import RunCheckpoint, Simulation

__all__ = ["load_state", "rebuild_step", "warm_impulses", "with_warm_start", "warm_started", "domain_split",
           "bead_domains", "packets_of", "one_step_problem", "serial_sweeps", "ContactProblem"]


def load_state(state_file):
    """The Simulation of a cached flowing state (.npz written by benchmarks/bench_sim.py)."""
    data = np.load(state_file, allow_pickle=False)
    arrays = {k: data[k] for k in data.files if k not in ("attrs", "info")}
    return Simulation.from_checkpoint(RunCheckpoint.from_store(arrays, json.loads(str(data["attrs"]))))


def rebuild_step(state_file, steps_before=50, last_tolerance=None):
    """One step's contact problem after a cached state, with the solver's own kernels.

    Runs ``steps_before`` solver steps from the state (contacts with impulses), the last of them
    at the impulse tolerance ``last_tolerance`` if given (else the solver's), then rebuilds the
    next step up to the sweeps: prediction, contact search, assembly.  Returns a namespace with
    the solver, the internal numbering (perm, inv), the kernels' arrays (ci, cj, C without
    impulses, V after gravity, rb, im, iI), the mean diameter d (m), and the caller-numbered contact
    lists of the last two steps (last, older) for the warm start; and the step's inputs to the
    kernels: positions x, intermediate positions x_m, velocities V0 at the start of the step, the
    alert distance (m), the Verlet candidates (cand_i, cand_j) and the contacts' nx, nz, gap.
    """
    sim = load_state(state_file)
    s = sim.solver
    s.omega = sim.config.drum.omega
    s.advance(steps_before - 1)
    older = s.contacts()
    if last_tolerance is None:
        s.advance(1)
    else:
        rule = (s.criterion, s.tol, s.max_it)
        s.criterion, s.tol, s.max_it = _nlgs.CRIT_IMPULSE, float(last_tolerance), 1_000_000
        s.advance(1)
        s.criterion, s.tol, s.max_it = rule
    last = s.contacts()
    st = s.state
    n = st.position.shape[0]
    perm, inv, b = s._packed()
    V = b.V
    x_m = np.ascontiguousarray(b.x + s.h * (1.0 - s.theta) * V[:n, :2])
    V0 = V.copy()
    V[:n, 0] += s.h * s.gravity[0]
    V[:n, 1] += s.h * s.gravity[1]
    alert = s._alert()
    d_max = 2.0 * float(st.radius.max())
    ci_, cj_ = _detect.candidate_pairs(x_m, b.rb, 0.0, 0.0, s.R, alert + s.skin, d_max + alert + s.skin)
    ci, cj, nx, nz, gap = _detect.filter_candidates(x_m, b.rb, 0.0, 0.0, s.R, alert, ci_, cj_)
    C = np.empty((ci.shape[0], _nlgs.N_COLS))
    _nlgs.assemble(_nlgs.Contacts(i=ci, j=cj, nx=nx, nz=nz, gap=gap), x_m, V0, b, s._step_params(alert), C)
    C[:, _nlgs.PN] = 0.0
    C[:, _nlgs.PT] = 0.0
    return SimpleNamespace(sim=sim, solver=s, n=n, perm=perm, inv=inv, ci=ci, cj=cj, C=C, V=V, rb=b.rb,
                           im=b.im, iI=b.iI, d=2.0 * float(st.radius.mean()), last=last, older=older,
                           x=b.x, x_m=x_m, V0=V0, alert=alert, cand_i=ci_, cand_j=cj_, nx=nx, nz=nz, gap=gap)


def warm_impulses(p, contacts):
    """(Pn, Pt, found) of p's contacts from a caller-numbered contact list (0 where absent)."""
    nc = p.ci.shape[0]
    pi, pj, ppn, ppt = p.solver._relabel(*contacts, p.inv, p.n)
    pn, pt, found, _ = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc)
    _detect.warm_start(p.ci, p.cj, pi, pj, ppn, ppt, pn, pt)
    _detect.warm_start(p.ci, p.cj, pi, pj, np.ones(pi.size), np.ones(pi.size), found, _)
    return pn, pt, found > 0


def with_warm_start(p, pn, pt):
    """(C, V) of problem p with the impulses (pn, pt) in the table and applied to the bodies."""
    C = p.C.copy()
    V = p.V.copy()
    _nlgs.apply_warm_start(C, _nlgs.ContactList(p.ci, p.cj, pn, pt), _nlgs.Bodies(p.x, V, p.rb, p.im, p.iI), 1)
    return C, V


def warm_started(state_file):
    """(p, C, V): the step after the cached state (:func:`rebuild_step`), its warm start applied
    (:func:`warm_impulses` of the state's last contacts, :func:`with_warm_start`)."""
    p = rebuild_step(state_file)
    pn, pt, _ = warm_impulses(p, p.last)
    C, V = with_warm_start(p, pn, pt)
    return p, C, V


def _domain_splits(p, domains):
    """The x (m) cutting problem p's beads into ``domains`` domains of equal count (as the solver cuts them)."""
    return np.quantile(p.x_m[:, 0], np.arange(1, domains) / domains)


def domain_split(p, domains, interleave=4, min_stretch=None, coloured=False):
    """(perm, starts) of problem p cut into ``domains`` domains along x at the beads' quantiles (as the
    solver cuts them), each group in list order interleaved from ``interleave`` stretches of at least
    ``min_stretch`` contacts (default: the solver's), the interface one group or, ``coloured``, one per
    boundary (the solver's sweep order, drumflow.sim._nlgs.domain_order; its phases:
    drumflow.sim._nlgs.group_phases(domains, coloured))."""
    min_stretch = p.solver.MIN_STRETCH if min_stretch is None else min_stretch
    return _nlgs.domain_order(p.ci, p.cj, p.x_m, _domain_splits(p, domains), p.n, _nlgs.ORDER_LIST, 0.0, 1.0,
                              interleave, min_stretch, coloured)


def bead_domains(p, domains):
    """Each bead's domain under :func:`domain_split` (the rule of drumflow.sim._nlgs.domain_order)."""
    return np.searchsorted(_domain_splits(p, domains), p.x_m[:, 0])


def packets_of(p, C, V, order, starts, phases=None):
    """(ps, pk, V4): the packets of the sweep order ``order`` (sweep position a is contact order[a] of
    p's list-ordered table C) grouped at ``starts`` in ``phases`` (default: the domains, then one
    interface), and the velocities V padded as the packet sweep takes them (drumflow.sim._packets)."""
    if phases is None:
        phases = _nlgs.group_phases(starts.shape[0] - 2, False)
    ps = _packets.packet_starts(starts)
    pk = _packets.packet_scratch(int(ps[-1]))
    _packets.build(starts, phases, ps, order, C, p.ci, p.cj,
                   _nlgs.Bodies(x=None, V=None, rb=p.rb, im=p.im, iI=p.iI), p.n, pk)
    V4 = np.zeros((V.shape[0], 4))
    _packets.pad_velocities(V, V4)
    return ps, pk, V4


def one_step_problem(state_file):
    """(ci, cj, C, V, rb, im, iI, d) of the step after the cached state, warm start applied (d in m)."""
    p = rebuild_step(state_file)
    pn, pt, _ = warm_impulses(p, p.last)
    C, V = with_warm_start(p, pn, pt)
    return p.ci, p.cj, C, V, p.rb, p.im, p.iI, p.d


def serial_sweeps(ci, cj, C, V, rb, im, iI, tol, max_it, accelerate=False, gamma_max=2.0):
    """(sweeps, final norm) of the solver's one-thread NLGS in list order on (C, V), updated in place:
    plain Gauss-Seidel, the impulse stopping rule; with ``accelerate`` the extrapolation between
    sweeps of ``solver.acceleration = "anderson"`` (steps of at most gamma_max times the last change)."""
    rule = _nlgs.SweepRule(tol=tol, max_it=max_it, criterion=_nlgs.CRIT_IMPULSE, v_ref=1.0, relax=1.0, symmetric=0,
                           gamma_max=float(gamma_max))
    ext = _accelerate.extrapolation_scratch(ci.shape[0], V.shape[0]) if accelerate else None
    return _nlgs.nlgs_serial(_nlgs.SweepTable(np.arange(ci.shape[0]), C, ci, cj),
                             _nlgs.Bodies(x=None, V=V, rb=rb, im=im, iI=iI), rule, ext)


class ContactProblem:
    """One step's contact problem (the kernels' arrays of :func:`one_step_problem`) as numpy
    operations over all contacts at once: the two halves of a Delassus product (the bodies'
    velocities of given impulses, the contacts' relative velocities of given velocities) and the
    projected Jacobi step built on them.  For studying solvers other than the sweeps
    (studies/apgd_study.py, benchmarks/jacobi_kernel.py); the contact law is the sweeps' own
    (:func:`drumflow.sim._nlgs._local_solve`)."""

    def __init__(self, ci, cj, C, V, rb, im, iI):
        self.ci, self.cj = ci.astype(np.int64), cj.astype(np.int64)
        self.nx, self.nz = C[:, _nlgs.NX].copy(), C[:, _nlgs.NZ].copy()
        self.wnn_inv, self.wtt_inv = C[:, _nlgs.WNN_INV].copy(), C[:, _nlgs.WTT_INV].copy()
        self.mu, self.target, self.wut = C[:, _nlgs.MU].copy(), C[:, _nlgs.TARGET].copy(), C[:, _nlgs.WUT].copy()
        self.P0 = np.stack([C[:, _nlgs.PN], C[:, _nlgs.PT]], axis=1)
        self.V0 = V.copy()
        self.rb, self.im, self.iI = rb, im, iI
        self.nb = V.shape[0]

    def velocities(self, P):
        """The bodies' velocities (N + W, 3) with the impulses P (nc, 2) instead of the warm start's."""
        dP = P - self.P0
        px = dP[:, 0] * self.nx - dP[:, 1] * self.nz
        pz = dP[:, 0] * self.nz + dP[:, 1] * self.nx
        V = self.V0.copy()
        nb, ci, cj = self.nb, self.ci, self.cj
        V[:, 0] += self.im * (np.bincount(ci, px, nb) - np.bincount(cj, px, nb))
        V[:, 1] += self.im * (np.bincount(ci, pz, nb) - np.bincount(cj, pz, nb))
        V[:, 2] -= self.rb * self.iI * (np.bincount(ci, dP[:, 1], nb) + np.bincount(cj, dP[:, 1], nb))
        return V

    def relative(self, V):
        """(u_n, u_t) of every contact with the bodies' velocities V."""
        ci, cj = self.ci, self.cj
        dvx = V[ci, 0] - V[cj, 0]
        dvz = V[ci, 1] - V[cj, 1]
        un = dvx * self.nx + dvz * self.nz
        ut = -dvx * self.nz + dvz * self.nx - self.rb[ci] * V[ci, 2] - self.rb[cj] * V[cj, 2] - self.wut
        return un, ut

    def projected_step(self, Y, rho):
        """proj(Y - rho D^-1 (u(Y) - target)): every contact's projected step at once."""
        un, ut = self.relative(self.velocities(Y))
        pn = np.maximum(Y[:, 0] - rho * (un - self.target) * self.wnn_inv, 0.0)
        lim = self.mu * pn
        pt = np.clip(Y[:, 1] - rho * ut * self.wtt_inv, -lim, lim)
        return np.stack([pn, pt], axis=1)

    def lambda_max(self, iterations=200, seed=0):
        """The largest eigenvalue of D^-1 W (power iteration on the linear part of the map)."""
        x = np.random.default_rng(seed).standard_normal(self.P0.shape)
        un0, ut0 = self.relative(self.velocities(self.P0))
        lam = 0.0
        for _ in range(iterations):
            # D^-1 W x: the velocity change of impulses x, seen by the contacts, scaled by D^-1
            un1, ut1 = self.relative(self.velocities(x + self.P0))
            y = np.stack([(un1 - un0) * self.wnn_inv, (ut1 - ut0) * self.wtt_inv], axis=1)
            lam = float(np.sqrt((y * y).sum() / (x * x).sum()))
            x = y / np.sqrt((y * y).sum())
        return lam
