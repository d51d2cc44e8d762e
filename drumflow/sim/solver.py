"""Plain-Python driver of the NSCD kernels: the state of the beads and one solver.

``Solver.advance(n)`` runs n Moreau-Jean steps (each one numba call) and
keeps the per-step NLGS statistics; nothing here loops over beads or contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import ARC, DISK, Geometry
from ..types import DrumflowError
from . import _nlgs, _numbering
from ._detect import grid_of
from .config import SimConfig

__all__ = ["BeadState", "Solver", "StepStats", "SimulationDiverged", "ContactLoad"]


def _threads_now() -> int:
    """The numba threads the kernels run on now (advance sets them for its call)."""
    import numba

    return numba.get_num_threads()


_GUARD_MIN_STEPS = 200  # steps before the share of capped steps is judged


@dataclass(frozen=True)
class ContactLoad:
    """The contact forces averaged over the steps of a window (docs/method.md, "Contact stress").

    stress : (N, 2, 2) each bead's share of sum f (x) l over its contacts (Pa m^2 = N per unit
             thickness; [a, b] = f_a l_b, compression positive): half of each bead pair's, all of a
             wall contact's
    wall_force : (2,) the force the beads exert on the walls, all together (N/m)
    wall_torque : the torque they exert on them about the drum centre (N, + counter-clockwise;
                  about the origin without a drum)
    steps : the steps averaged over
    """

    stress: np.ndarray
    wall_force: np.ndarray
    wall_torque: float
    steps: int


class SimulationDiverged(DrumflowError):
    """The runtime guard stopped the run: NaN, a bead out of the drum (or the geometry's box), a
    large overlap, or the iteration cap hit too often.  The message says which, where and when."""


@dataclass
class BeadState:
    """Mutable state of the beads, lab frame, SI; 2D per unit thickness.

    position (N, 2) m, velocity (N, 2) m/s, spin (N,) rad/s (+CCW), radius (N,) m,
    mass (N,) kg/m = rho pi r^2, inertia (N,) kg m = m r^2 / 2.
    """

    position: np.ndarray
    velocity: np.ndarray
    spin: np.ndarray
    radius: np.ndarray
    density: float
    time: float = 0.0
    step: int = 0

    def __post_init__(self):
        self.position = np.ascontiguousarray(self.position, dtype=np.float64)
        self.velocity = np.ascontiguousarray(self.velocity, dtype=np.float64)
        self.spin = np.ascontiguousarray(self.spin, dtype=np.float64)
        self.radius = np.ascontiguousarray(self.radius, dtype=np.float64)

    @property
    def mass(self) -> np.ndarray:
        return self.density * np.pi * self.radius**2

    @property
    def inertia(self) -> np.ndarray:
        return 0.5 * self.mass * self.radius**2

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J/m)."""
        m = self.mass
        return float(0.5 * np.sum(m * np.sum(self.velocity**2, axis=1)) + 0.5 * np.sum(self.inertia * self.spin**2))


@dataclass
class StepStats:
    """Running NLGS statistics over the steps taken so far."""

    steps: int = 0
    iterations: int = 0
    capped: int = 0
    contacts: int = 0
    active: int = 0
    max_overlap: float = 0.0
    overlap_sum: float = 0.0
    overlap_count: int = 0
    last_iterations: int = 0
    last_residual: float = 0.0
    last_contacts: int = 0
    max_residual: float = 0.0
    history: list = field(default_factory=list)

    def mean(self, what: str) -> float:
        return getattr(self, what) / self.steps if self.steps else 0.0

    @property
    def mean_overlap(self) -> float:
        """Mean overlap (m) over the contacts that overlap at the end of their step."""
        return self.overlap_sum / self.overlap_count if self.overlap_count else 0.0


class Solver:
    """NSCD solver for disks in a geometry: the rotating drum by default (docs/method.md,
    "Simulation"; "Geometries").

    ``geometry`` (a :class:`~drumflow.geometry.Geometry`; default the config's drum) gives the
    walls, periodic x and the re-injection of a silo; it can be replaced between calls to
    :meth:`advance` when the contact list is reset (:meth:`set_contacts`), e.g. a silo settled
    with its outlet closed.  omega (rad/s) turns every arc of the geometry and can be changed
    between calls (settling at rest, then rotation); ``gravity`` (m/s^2, a vector) overrides the
    geometry's (the drum's: the config's (0, -g)), e.g. to switch it off in a collision test.
    ``record_history`` keeps one row per step: (step, iterations, residual, contacts, active, max
    overlap).  Beads re-injected so far: ``outflow`` (count) and ``outflow_log`` (time s, count
    of each re-injection).
    """

    CHUNK = 50  # steps per numba call; the alert distance is updated between calls
    measure_load = True  # add each step's contact forces to the contact load (take_load); off: not measured
    # solver.interleave cuts a domain's sweep into stretches of at least this many contacts:
    # in a 120-bead pile, stretches of 75 contacts let the settled pile jitter more
    # (docs/method.md, "Interleaved sweep"), and small drums gain little
    MIN_STRETCH = 1024
    # solver.acceleration = "anderson": a step between sweeps of at most this many times the last
    # change of the impulses (drumflow/sim/_accelerate.py)
    GAMMA_MAX = 2.0

    def __init__(self, config: SimConfig, state: BeadState, *, omega: float = 0.0,
                 gravity: tuple[float, float] | None = None, record_history: bool = False,
                 geometry: Geometry | None = None):
        self.config = config
        self.state = state
        self.omega = float(omega)
        self.record_history = record_history
        s = config.solver
        self.h = s.dt
        self.theta = s.theta
        # stopping rule: the relative impulse change, or the RMS velocity change in sqrt(g d)
        self.criterion = _nlgs.CRIT_VELOCITY if s.criterion == "velocity" else _nlgs.CRIT_IMPULSE
        self.tol = s.velocity_tolerance if s.criterion == "velocity" else s.tolerance
        self.v_ref = float(np.sqrt(config.gravity * 2.0 * float(state.radius.mean())))
        self.max_it = s.max_iterations
        self.relax = s.relaxation
        self.order = _nlgs.ORDER_GRAVITY if s.order == "gravity" else _nlgs.ORDER_LIST
        self.symmetric = int(s.symmetric)
        self.interleave = int(s.interleave)
        self.lanes = int(s.lanes)
        self.coloured = s.interfaces == "coloured"
        self.accelerate = s.acceleration == "anderson"
        # profile = True: self.timers accumulates the wall time (s) of each phase of a step
        # (a _nlgs.PhaseTimes); off by default (no clock is read)
        self.profile = False
        self.timers = _nlgs.PhaseTimes()
        if geometry is None:
            geometry = Geometry.drum(config.drum.radius, gravity=(0.0, -config.gravity))
        self.geometry = geometry
        if gravity is None:
            gravity = (0.0, -config.gravity) if geometry.kind == "drum" else geometry.gravity
        self.gravity = (float(gravity[0]), float(gravity[1]))
        self.outflow = 0
        self.outflow_log: list[tuple[float, int]] = []
        r = state.radius
        self.inv_m = 1.0 / state.mass
        self.inv_I = 1.0 / state.inertia
        self.alert_base = s.alert * float(r.min()) * 2.0
        self.prev_i = np.empty(0, np.int64)
        self.prev_j = np.empty(0, np.int64)
        self.prev_pn = np.empty(0)
        self.prev_pt = np.empty(0)
        self.stats = StepStats()
        # Verlet list of candidate contacts (skin: extra search distance, m)
        self.skin = 0.5 * float(2.0 * state.radius.mean())
        self.reset_load()
        self._cand_i = np.empty(0, np.int64)
        self._cand_j = np.empty(0, np.int64)
        self._x_build = np.zeros_like(state.position)
        self._cand_state = np.array([1, 0], np.int64)  # [rebuild now, rebuilds so far]
        self._cand_alert = 0.0
        self._cand_perm = np.empty(0, np.int64)
        self._cand_geometry = None  # the geometry whose walls the list's wall pairs (j = N + w) index
        # run_steps' work arrays (_nlgs.Workspace), kept from call to call, and what they were made for
        self._work = None
        self._work_key = None
        # fraction of an overlap removed per step (settling only; 0 = plain NSCD)
        self.restore = 0.0
        self.restore_free = 0.005 * 2.0 * float(state.radius.mean())  # overlaps below 0.5% d are left alone
        # time = t0 + step * h: no accumulated round-off in the frame times
        self.t0 = state.time - state.step * self.h
        # numba threads of this solver's kernels (0: numba's default); applied around each
        # advance() call and restored after it, so that no process-wide setting leaks out
        self.threads = int(s.threads)

    @property
    def R(self) -> float:
        """The drum's radius (m): the geometry's first arc (a geometry without one has none)."""
        return self._arc().radius

    @property
    def center(self) -> tuple[float, float]:
        """The drum's centre (m): the geometry's first arc's."""
        return self._arc().center

    def _arc(self):
        if not self.geometry.arcs:
            raise DrumflowError(f"solver: a {self.geometry.kind} geometry has no drum (no arc wall)")
        return self.geometry.arcs[0]

    def _splits(self) -> np.ndarray:
        """x positions cutting the beads into ``solver.domains`` groups of equal count."""
        n_dom = self.config.solver.domains
        if n_dom <= 1:
            return np.empty(0)
        q = np.arange(1, n_dom) / n_dom
        return np.ascontiguousarray(np.quantile(self.state.position[:, 0], q))

    def _alert(self) -> float:
        # the alert distance must exceed the relative motion over a step
        v = self.state.velocity
        vmax = float(np.sqrt((v**2).sum(axis=1).max())) if v.size else 0.0
        vmax += abs(self.omega) * max((a.radius for a in self.geometry.arcs), default=0.0)
        # rounded up to steps of alert_base / 4, so that it seldom changes (each change
        # rebuilds the Verlet list)
        q = 0.25 * self.alert_base
        return max(self.alert_base, q * np.ceil(2.0 * self.h * vmax / q))

    def _ordering(self) -> np.ndarray:
        """Internal bead order: serpentine strips of width 4 d along x (a space-filling walk).

        Neighbours then sit close in memory, and each x-domain of the parallel sweep owns a
        contiguous block of bodies (no two threads write the same cache line).
        """
        x = self.state.position
        width = 4.0 * 2.0 * float(self.state.radius.mean())
        f = np.floor((x[:, 0] - self.geometry.box[0]) / width)  # each bead's strip
        if not f.size:
            return np.empty(0, np.int64)
        with np.errstate(invalid="ignore"):  # a non-finite x: its strip's parity is moot
            z = np.where(f % 2 == 0, x[:, 1], -x[:, 1])
        if not np.isfinite(f).all() or f.max() - f.min() > 4 * f.size:
            # a bead far out, or not finite (a diverged state, which the guard stops after this
            # chunk): numpy's sort, which takes any key; the counting sort needs few strips
            return np.lexsort((z, f))
        return _numbering.strip_walk((f - f.min()).astype(np.int64), z)  # np.lexsort((z, f)), as a counting sort

    @staticmethod
    def _relabel(ci, cj, pn, pt, new_of_old, n):
        """Contacts under a new numbering of the n beads (walls j >= n keep theirs), pairs as
        (min, max), sorted by (i, j).

        Swapping i and j flips n and t, so (Pn, Pt) keep their values."""
        return _numbering.relabel(np.ascontiguousarray(ci, np.int64), np.ascontiguousarray(cj, np.int64),
                                  np.ascontiguousarray(pn, np.float64), np.ascontiguousarray(pt, np.float64),
                                  np.ascontiguousarray(new_of_old, np.int64), int(n))

    def advance(self, n_steps: int = 1) -> None:
        """Run n Moreau-Jean steps (in numba calls of at most ``CHUNK`` steps).

        Inside a call the beads are renumbered (:meth:`_ordering`) at the start of each
        chunk; the state, frames and contact lists outside always use the caller's order.
        The kernels run on ``threads`` numba threads (config ``solver.threads``; numba's
        setting is thread-local and restored on return).
        """
        if not self.threads:
            return self._advance(n_steps)
        import numba

        before = numba.get_num_threads()
        numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        try:
            self._advance(n_steps)
        finally:
            numba.set_num_threads(before)

    def _packed(self):
        """The beads in the internal numbering (:meth:`_ordering`), as the kernels take them.

        Returns (perm, inv, bodies): perm maps internal to caller's index, inv the reverse,
        bodies a :data:`_nlgs.Bodies` with (v_x, v_z, w) per bead and wall w as body N + w
        (infinite mass; zero radius but for a glued bead)."""
        st = self.state
        n = st.position.shape[0]
        perm = self._ordering()
        inv = np.empty(n, np.int64)
        inv[perm] = np.arange(n)
        table = self._walls()
        n_walls = table.shape[0]
        V = np.zeros((n + n_walls, 3))
        V[:n, :2] = st.velocity[perm]
        V[:n, 2] = st.spin[perm]
        # walls (glued beads among them) never move under an impulse: 1/m = 1/I = 0, which the packet
        # sweep (solver.lanes = 4) relies on when lanes share a wall
        zero = np.zeros(n_walls)
        r_wall = np.where(table[:, 0] == DISK, table[:, 5], 0.0)
        bodies = _nlgs.Bodies(x=np.ascontiguousarray(st.position[perm]), V=V,
                              rb=np.append(st.radius[perm], r_wall), im=np.append(self.inv_m[perm], zero),
                              iI=np.append(self.inv_I[perm], zero))
        return perm, inv, bodies

    def _walls(self, omega: float | None = None) -> np.ndarray:
        """The geometry's wall table (:meth:`Geometry.wall_table`), built once per geometry (an incline's
        base has hundreds of glued beads); with omega, a copy whose arcs turn at omega (rad/s)."""
        cached = getattr(self, "_wall_cache", None)
        if cached is None or cached[0] is not self.geometry:
            cached = self._wall_cache = (self.geometry, self.geometry.wall_table())
        table = cached[1]
        if omega is None:
            return table
        table = table.copy()
        table[table[:, 0] == ARC, 6] = omega
        return table

    def _step_params(self, alert: float):
        """The scalars of a step (a :data:`_nlgs.StepParams`) for the alert distance (m) given."""
        m = self.config.materials
        d_max = 2.0 * float(self.state.radius.max())
        f = float
        rule = _nlgs.SweepRule(tol=f(self.tol), max_it=int(self.max_it), criterion=int(self.criterion),
                               v_ref=f(self.v_ref), relax=f(self.relax), symmetric=int(self.symmetric),
                               gamma_max=f(self.GAMMA_MAX), two_ended=int(self.coloured and _threads_now() == 2))
        geo = self.geometry
        period = f(geo.period)
        cell = d_max + alert
        x0, z0, ncx, ncz, width = grid_of(geo.box, cell + self.skin, period)
        tcx, tcz = geo.torque_center
        return _nlgs.StepParams(
            gx=f(self.gravity[0]), gz=f(self.gravity[1]), walls=self._walls(omega=f(self.omega)),
            period=period, grid=(f(x0), f(z0), int(ncx), int(ncz), f(width)), tcx=f(tcx), tcz=f(tcz),
            h=f(self.h), theta=f(self.theta),
            e_bead=f(m.restitution_bead), e_wall=f(m.restitution_wall),
            mu_bead=f(m.friction_bead), mu_wall=f(m.friction_wall),
            alert=f(alert), cell=f(cell), nlgs=rule, restore=f(self.restore),
            restore_free=f(self.restore_free), skin=f(self.skin), order=int(self.order),
            interleave=int(self.interleave), min_stretch=int(self.MIN_STRETCH), lanes=int(self.lanes),
            coloured=int(self.coloured), profile=int(self.profile))

    def _advance(self, n_steps: int) -> None:
        st = self.state
        n = st.position.shape[0]
        left = int(n_steps)
        while left > 0:
            k = min(left, self.CHUNK)
            alert = self._alert()
            splits = self._splits()
            perm, inv, bodies = self._packed()
            x, V = bodies.x, bodies.V
            pi, pj, ppn, ppt = self._relabel(self.prev_i, self.prev_j, self.prev_pn, self.prev_pt, inv, n)
            if (alert != self._cand_alert or not np.array_equal(perm, self._cand_perm)
                    or self.geometry is not self._cand_geometry):
                # the Verlet list holds for one alert distance, numbering and wall table (a silo's
                # outlet opens after settling: a wall fewer)
                self._cand_state[0] = 1
                self._cand_alert = alert
                self._cand_perm = perm
                self._cand_geometry = self.geometry
            rows = np.zeros((k, _nlgs.N_STATS))
            seconds = np.zeros(_nlgs.N_PHASES)  # the phases' wall time in this call (with profile)
            verlet = _nlgs.Verlet(cand_i=self._cand_i, cand_j=self._cand_j, x_build=self._x_build,
                                  state=self._cand_state)
            load = _nlgs.Load(stress=np.zeros((n if self.measure_load else 0, 4)), wall=np.zeros(3))
            accelerate = True if self.accelerate else None
            last, verlet, self._work = _nlgs.run_steps(k, bodies, self._step_params(alert), splits,
                                                       _nlgs.ContactList(pi, pj, ppn, ppt), rows, verlet, seconds,
                                                       load, accelerate, self._workspace(bodies, splits, accelerate))
            if self.measure_load:
                self._stress_sum[perm] += load.stress
                self._wall_sum += load.wall
                self._load_steps += k
            if self.profile:
                self.timers.add(seconds)
            self._cand_i, self._cand_j = verlet.cand_i, verlet.cand_j
            self.prev_i, self.prev_j, self.prev_pn, self.prev_pt = self._relabel(*last, perm, n)
            st.position[perm] = x
            st.velocity[perm] = V[:n, :2]
            st.spin[perm] = V[:n, 2]
            for row in rows:
                st.step += 1
                self._record(row)
            st.time = self.t0 + st.step * self.h
            self._boundaries()
            self._guard(rows)
            left -= k

    def _workspace(self, bodies, splits, accelerate):
        """run_steps' work arrays, kept from call to call (:data:`_nlgs.Workspace`), new when the bodies,
        the domains, the lanes or the extrapolation differ from the last call's."""
        n, nb = bodies.x.shape[0], bodies.V.shape[0]
        n_domains = splits.shape[0] + 1 if splits.shape[0] > 0 else 0
        key = (n, nb, n_domains, int(self.lanes), accelerate is not None)
        if self._work is None or self._work_key != key:
            self._work = _nlgs.workspace(n, nb, n_domains, int(self.lanes), accelerate)
            self._work_key = key
        return self._work

    def _boundaries(self) -> None:
        """After a chunk: periodic x wrapped back into its period, fallen beads re-injected (the
        Verlet list sees the jump and is rebuilt)."""
        st = self.state
        geo = self.geometry
        if geo.periodic is not None:
            st.position[:, 0] = geo.periodic.wrap(st.position[:, 0])
        if geo.inflow is not None:
            moved = geo.inflow.reinject(st.position, st.velocity, st.spin, st.radius)
            if moved.size:
                self.outflow += int(moved.size)
                self.outflow_log.append((float(st.time), int(moved.size)))

    def _guard(self, rows) -> None:
        """Stop the run (SimulationDiverged) when the last chunk left a state not worth going on from."""
        st = self.state
        s = self.config.solver
        t = f"t = {st.time:.4f} s (step {st.step})"
        bad = ~(np.isfinite(st.position).all(axis=1) & np.isfinite(st.velocity).all(axis=1)
                & np.isfinite(st.spin))
        if bad.any():
            raise SimulationDiverged(f"simulation diverged at {t}: non-finite position or velocity of "
                                     f"bead {int(np.flatnonzero(bad)[0])}; try a smaller solver.dt")
        d_min = 2.0 * float(st.radius.min())
        limit = s.guard_overlap * d_min
        out = self.geometry.escaped(st.position, st.radius)
        if out.max() > limit:
            k = int(np.argmax(out))
            where = "the drum wall" if self.geometry.arcs else "the geometry's box"
            raise SimulationDiverged(f"simulation diverged at {t}: bead {k} is {out[k] / d_min:.2f} d_min "
                                     f"outside {where} (solver.guard_overlap = {s.guard_overlap:g}); "
                                     "try a smaller solver.dt")
        worst = float(rows[:, _nlgs.S_MAX_OVERLAP].max()) if rows.size else 0.0
        if worst > limit:
            raise SimulationDiverged(f"simulation diverged at {t}: a contact overlaps by {worst / d_min:.2f} "
                                     f"d_min > solver.guard_overlap = {s.guard_overlap:g}; try a smaller "
                                     "solver.dt or tolerance")
        st_ = self.stats
        if st_.steps >= _GUARD_MIN_STEPS and st_.capped > s.guard_capped_share * st_.steps:
            raise SimulationDiverged(f"NLGS not converging at {t}: {st_.capped} of {st_.steps} steps hit "
                                     f"solver.max_iterations = {self.max_it} (more than "
                                     f"solver.guard_capped_share = {s.guard_capped_share:g}); raise "
                                     "max_iterations or the tolerance")

    def _record(self, row) -> None:
        s = self.stats
        it = int(row[_nlgs.S_SWEEPS])
        residual = float(row[_nlgs.S_RESIDUAL])
        s.steps += 1
        s.iterations += it
        s.capped += int(it >= self.max_it and residual >= self.tol)
        s.contacts += int(row[_nlgs.S_CONTACTS])
        s.active += int(row[_nlgs.S_CLOSED])
        s.max_overlap = max(s.max_overlap, float(row[_nlgs.S_MAX_OVERLAP]))
        s.overlap_sum += float(row[_nlgs.S_SUM_OVERLAP])
        s.overlap_count += int(row[_nlgs.S_N_OVERLAP])
        s.last_iterations = it
        s.last_residual = residual
        s.last_contacts = int(row[_nlgs.S_CONTACTS])
        s.max_residual = max(s.max_residual, residual)
        if self.record_history:
            s.history.append((self.state.step, it, residual, int(row[_nlgs.S_CONTACTS]),
                              int(row[_nlgs.S_CLOSED]), float(row[_nlgs.S_MAX_OVERLAP])))

    def take_load(self) -> ContactLoad:
        """The contact load averaged over the steps since the last call (or :meth:`reset_load`), and
        the sums restarted."""
        k = max(self._load_steps, 1)
        load = ContactLoad(stress=(self._stress_sum / k).reshape(-1, 2, 2), wall_force=self._wall_sum[:2] / k,
                           wall_torque=float(self._wall_sum[2] / k), steps=int(self._load_steps))
        self.reset_load()
        return load

    def reset_load(self) -> None:
        """Restart the sums of the contact load (e.g. at the start of a frame's steps)."""
        self._stress_sum = np.zeros((self.state.position.shape[0], 4))
        self._wall_sum = np.zeros(3)
        self._load_steps = 0

    def contacts(self):
        """The last step's contact list: (i, j, Pn, Pt), j = N + w (N the bead count) for wall w."""
        return self.prev_i.copy(), self.prev_j.copy(), self.prev_pn.copy(), self.prev_pt.copy()

    @property
    def list_rebuilds(self) -> int:
        """Cell-list searches so far (the Verlet list is rebuilt only when beads have moved)."""
        return int(self._cand_state[1])

    def set_contacts(self, ci, cj, pn, pt) -> None:
        """Restore a contact list (resuming from a checkpoint)."""
        self._cand_state[0] = 1
        self.prev_i = np.ascontiguousarray(ci, np.int64)
        self.prev_j = np.ascontiguousarray(cj, np.int64)
        self.prev_pn = np.ascontiguousarray(pn, np.float64)
        self.prev_pt = np.ascontiguousarray(pt, np.float64)
