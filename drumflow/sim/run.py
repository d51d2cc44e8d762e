"""The drum protocol: fill, settle at rest, rotate the transient, record frames.

:func:`simulate` returns a :class:`Simulation`; iterating it runs the protocol
and yields :class:`~drumflow.types.Frame` objects (the caller writes them,
e.g. with ``drumflow.io``).  A checkpoint taken after any frame resumes the
run exactly where it stopped.
"""

from __future__ import annotations

import json
import math
import time as _time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np

from ..types import Drum, DrumflowError, Frame
from .config import SimConfig, config_from_dict
from .fill import FillReport, box_fill_report, fill_report, initial_packing
from .solver import BeadState, Solver, StepStats

__all__ = ["RunCheckpoint", "Simulation", "simulate"]

_SETTLE_CHECK = 50  # steps between settling checks
_TRANSIENT_CHUNK = 500  # steps per solver call in the transient
TRANSIENT_CHECKPOINT_STEPS = 5000  # steps between checkpoints of the transient (a multiple of the chunk)


PHASES = ("fill", "transient", "record", "done")  # the protocol's phases, in order


@dataclass(frozen=True, eq=False)
class RunCheckpoint:
    """Everything that resumes a run of the protocol exactly (SI units, as in the simulator).

    config        : the run's SimConfig
    step, time    : solver step count and simulated time (s)
    phase         : one of PHASES
    frames_done   : frames recorded so far; transient_done: steps of the transient taken so far
    rotation_start, settle_time : simulated times (s) where the rotation started, settling ended
    fill          : FillReport after settling (None before)
    position, velocity, spin, radius : bead state, (N, 2) m, (N, 2) m/s, (N,) rad/s, (N,) m
    contact_*     : the contact list and its impulses (warm start of the next step)
    summary       : the run summary, stored with the last checkpoint of a finished run
    outflow       : beads re-injected so far (a silo), and outflow_series: the count at each
                    recorded frame

    :meth:`to_store` / :meth:`from_store` turn it into the arrays and attributes that
    ``drumflow.io.TrajectoryWriter.write_checkpoint`` keeps (docs/formats.md, section 3).
    """

    config: SimConfig
    step: int
    time: float
    phase: str
    frames_done: int
    transient_done: int
    rotation_start: float
    settle_time: float
    fill: FillReport | None
    position: np.ndarray
    velocity: np.ndarray
    spin: np.ndarray
    radius: np.ndarray
    contact_i: np.ndarray
    contact_j: np.ndarray
    contact_pn: np.ndarray
    contact_pt: np.ndarray
    summary: dict | None = None
    outflow: int = 0
    outflow_series: tuple = ()

    _ARRAYS = ("position", "velocity", "spin", "radius", "contact_i", "contact_j", "contact_pn", "contact_pt")

    def __post_init__(self):
        if self.phase not in PHASES:
            raise DrumflowError(f"checkpoint: phase {self.phase!r} is not one of {', '.join(PHASES)}")

    def with_summary(self, summary: dict) -> RunCheckpoint:
        return replace(self, summary=dict(summary))

    def to_store(self) -> tuple[dict, dict]:
        """(arrays, attributes) in the stored layout: config, fill and summary as JSON text."""
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        attrs = {"step": self.step, "time": self.time, "phase": self.phase, "frames_done": self.frames_done,
                 "transient_done": self.transient_done, "rotation_start": self.rotation_start,
                 "settle_time": self.settle_time, "config": self.config.to_json(),
                 "fill": json.dumps(None if self.fill is None else self.fill.__dict__)}
        if self.outflow or self.outflow_series:
            attrs["outflow"] = int(self.outflow)
            attrs["outflow_series"] = json.dumps(list(self.outflow_series))
        if self.summary is not None:
            attrs["summary"] = json.dumps(self.summary)
        return arrays, attrs

    @classmethod
    def from_store(cls, arrays: dict, attrs: dict) -> RunCheckpoint:
        """Inverse of :meth:`to_store`; a missing entry is refused naming it."""
        try:
            fill = _json(attrs.get("fill", "null"))
            summary = attrs.get("summary")
            return cls(
                config=config_from_dict(_json(attrs["config"]), stored=True), step=int(attrs["step"]),
                time=float(attrs["time"]), phase=str(attrs["phase"]), frames_done=int(attrs["frames_done"]),
                transient_done=int(attrs.get("transient_done", 0)),
                rotation_start=float(attrs["rotation_start"]), settle_time=float(attrs["settle_time"]),
                fill=FillReport(**fill) if fill else None,
                summary=None if summary is None else dict(_json(summary)),
                outflow=int(attrs.get("outflow", 0)), outflow_series=tuple(_json(attrs.get("outflow_series", "[]"))),
                **{name: np.asarray(arrays[name]) for name in cls._ARRAYS})
        except KeyError as exc:
            raise DrumflowError(f"checkpoint: missing entry {exc.args[0]!r}") from None


def _json(value):
    """A stored JSON attribute: text to decode, or already decoded by the reader."""
    return json.loads(value) if isinstance(value, (str, bytes)) else value


@contextmanager
def _load_off(solver):
    """The solver's contact load not summed inside (settling, the transient: no frame keeps it), and
    as it was (the caller's choice) after, also when a step raises."""
    measured, solver.measure_load = solver.measure_load, False
    try:
        yield
    finally:
        solver.measure_load = measured


class Simulation:
    """One run of the protocol (docs/formats.md, section 2): the drum's, or a silo's or incline's.

    Attributes available before iterating: ``geometry`` (:class:`~drumflow.geometry.Geometry`),
    ``drum`` (:class:`Drum`, omega of the rotation phase; for a silo or incline a stand-in: the
    circle around the geometry's box, at rest), ``diameter`` (N,) m, ``config``.  After settling:
    ``fill`` (:class:`FillReport`).  ``solver.stats`` holds the NLGS statistics.  A silo or
    incline settles in :meth:`Geometry.settling` (outlet closed, slope level), then flows for
    geometry.transient_time and records over geometry.record_time (s).

    ``on_transient_checkpoint``: a callable (no argument) called every
    :data:`TRANSIENT_CHECKPOINT_STEPS` steps of the transient, where :meth:`checkpoint`
    resumes the run exactly (the caller stores it; the simulator does no I/O).
    """

    SETTLE_RESTORE = 0.2  # overlap fraction removed per step while settling (the collapse of the fill)

    def __init__(self, config: SimConfig, *, progress: bool = False, record_history: bool = False):
        self.config = config
        self.progress = progress
        self.rng = np.random.default_rng(config.seed)
        state = initial_packing(config, self.rng)
        self.geometry = config.make_geometry()
        settling = self.geometry.settling()
        self.solver = Solver(config, state, omega=0.0, record_history=record_history, geometry=settling)
        self.diameter = 2.0 * state.radius.copy()
        if config.kind == "drum":
            self.drum = Drum(radius=config.drum.radius, center=(0.0, 0.0), omega=config.drum.omega,
                             gravity=(0.0, -config.gravity))
        else:
            x0, z0, x1, z1 = self.geometry.box
            self.drum = Drum(radius=0.5 * float(np.hypot(x1 - x0, z1 - z0)), center=(0.5 * (x0 + x1), 0.5 * (z0 + z1)),
                             omega=0.0, gravity=self.geometry.gravity)
        self.outflow_series: list[int] = []
        self.fill: FillReport | None = None
        self.settle_stats: StepStats | None = None
        self.phase = "fill"          # fill -> transient -> record -> done
        self.frames_done = 0
        self.transient_done = 0      # steps of the transient taken so far
        self.on_transient_checkpoint = None
        self.rotation_start = math.nan
        self.settle_time = math.nan
        self.wall_time = 0.0

    # -- protocol -----------------------------------------------------------------
    @property
    def state(self) -> BeadState:
        return self.solver.state

    @property
    def turn_period(self) -> float:
        om = abs(self.config.drum.omega) if self.config.kind == "drum" else 0.0
        return 2.0 * math.pi / om if om > 0 else 0.0

    @property
    def steps_per_frame(self) -> int:
        p = self.config.protocol
        if self.config.kind != "drum":
            interval = self.config.geometry.record_time / p.frames
        else:
            interval = p.record_turns * self.turn_period / p.frames if self.turn_period else p.record_turns / p.frames
        return max(1, int(round(interval / self.config.solver.dt)))

    def _transient_steps(self) -> int:
        p = self.config.protocol
        if self.config.kind != "drum":
            return int(round(self.config.geometry.transient_time / self.config.solver.dt))
        return int(round(p.transient_turns * self.turn_period / self.config.solver.dt))

    def _flow_geometry(self) -> None:
        """The solver in the geometry of the flow (after settling in :meth:`Geometry.settling`)."""
        solver = self.solver
        solver.geometry = self.geometry
        solver.gravity = (0.0, -self.config.gravity) if self.config.kind == "drum" else self.geometry.gravity

    def total_steps(self) -> int:
        """Steps of the rotation phases (transient + recording)."""
        return self._transient_steps() + self.config.protocol.frames * self.steps_per_frame

    def settle(self) -> FillReport:
        """Let the pile come to rest in the drum at rest (omega = 0)."""
        p = self.config.protocol
        solver = self.solver
        solver.omega = 0.0
        solver.restore = self.SETTLE_RESTORE
        max_steps = int(round(p.settle_time / self.config.solver.dt))
        done = 0
        bar = _bar(self.progress, max_steps, "settle")
        with _load_off(solver):
            while done < max_steps:
                n = min(_SETTLE_CHECK, max_steps - done)
                solver.advance(n)
                done += n
                _update(bar, n, solver)
                vmax = float(np.sqrt((self.state.velocity**2).sum(axis=1).max()))
                if vmax < p.settle_speed and done >= 4 * _SETTLE_CHECK:
                    break
        _close(bar)
        solver.restore = 0.0
        self.state.velocity[:] = 0.0
        self.state.spin[:] = 0.0
        solver.set_contacts(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0), np.empty(0))
        self.settle_time = self.state.time
        # statistics of the rotation phases start afresh (the settling collapse has its own)
        self.settle_stats = solver.stats
        solver.stats = StepStats()
        if self.config.kind == "drum":
            self.fill = fill_report(self.state, self.config.drum.radius)
        else:
            x0, _, x1, z1 = self.geometry.box
            floor = 0.0 if self.geometry.fixed is None else float(self.geometry.fixed.radius.max())
            self.fill = box_fill_report(self.state, x0, x1, floor, z1 - floor)
        self._flow_geometry()
        self.phase = "transient"
        return self.fill

    def __iter__(self) -> Iterator[Frame]:
        t0 = _time.perf_counter()
        if self.phase == "fill":
            self.settle()
        solver = self.solver
        solver.omega = self.config.drum.omega
        if self.phase == "transient":
            if self.transient_done == 0:
                self.rotation_start = self.state.time
            n = self._transient_steps()
            bar = _bar(self.progress, n - self.transient_done, "transient")
            with _load_off(solver):
                while self.transient_done < n:
                    k = min(_TRANSIENT_CHUNK, n - self.transient_done)
                    solver.advance(k)
                    self.transient_done += k
                    _update(bar, k, solver)
                    if (self.on_transient_checkpoint is not None and self.transient_done < n
                            and self.transient_done % TRANSIENT_CHECKPOINT_STEPS == 0):
                        self.on_transient_checkpoint()
            _close(bar)
            self.phase = "record"
        frames = self.config.protocol.frames
        spf = self.steps_per_frame
        bar = _bar(self.progress, (frames - self.frames_done) * spf, "record")
        st = self.state
        while self.frames_done < frames:
            solver.reset_load()  # the contact load of this frame: the mean over its steps
            # the last step alone, so that its displacement gives the step-averaged velocity
            if spf > 1:
                solver.advance(spf - 1)
            before = st.position.copy()
            solver.advance(1)
            step_mean = self._step_mean(st.position - before, st)
            _update(bar, spf, solver)
            self.frames_done += 1
            self.outflow_series.append(int(solver.outflow))
            if self.frames_done == frames:
                self.phase = "done"
            self.wall_time += _time.perf_counter() - t0
            t0 = _time.perf_counter()
            load = solver.take_load()
            yield Frame(step=st.step, time=st.time, position=st.position.copy(),
                        velocity=st.velocity.copy(), angular_velocity=st.spin.copy(),
                        step_mean_velocity=step_mean, contact_stress=load.stress, wall_force=load.wall_force,
                        wall_torque=load.wall_torque)
        _close(bar)
        self.wall_time += _time.perf_counter() - t0

    def _step_mean(self, moved: np.ndarray, st: BeadState) -> np.ndarray:
        """The velocity averaged over the last step from its displacement (m), across periodic x;
        a bead re-injected in that step (it jumped) gets its end-of-step velocity."""
        geo = self.geometry
        if geo.periodic is not None:
            moved[:, 0] = geo.periodic.image(moved[:, 0])
        dt = self.config.solver.dt
        v = moved / dt
        if geo.inflow is not None:
            jumped = np.hypot(*(moved - st.velocity * dt).T) > st.radius
            v[jumped] = st.velocity[jumped]
        return v

    # -- checkpoints ----------------------------------------------------------------
    def checkpoint(self) -> RunCheckpoint:
        """The state that resumes this run exactly (see :meth:`from_checkpoint`)."""
        st = self.state
        ci, cj, pn, pt = self.solver.contacts()
        return RunCheckpoint(
            config=self.config, step=int(st.step), time=float(st.time), phase=self.phase,
            frames_done=int(self.frames_done), transient_done=int(self.transient_done),
            rotation_start=float(self.rotation_start), settle_time=float(self.settle_time), fill=self.fill,
            position=st.position.copy(), velocity=st.velocity.copy(), spin=st.spin.copy(),
            radius=st.radius.copy(), contact_i=ci, contact_j=cj, contact_pn=pn, contact_pt=pt,
            outflow=int(self.solver.outflow), outflow_series=tuple(self.outflow_series))

    @classmethod
    def from_checkpoint(cls, checkpoint: RunCheckpoint, *, threads: int | None = None,
                        progress: bool = False) -> Simulation:
        """Rebuild a run from :meth:`checkpoint`; iterating it continues the protocol.

        threads: run on this many numba threads instead of the stored ``solver.threads`` (the
        thread count never changes results: docs/method.md, "Parallel sweep").
        """
        ck = checkpoint
        cfg = ck.config
        if threads is not None and threads != cfg.solver.threads:
            cfg = replace(cfg, solver=replace(cfg.solver, threads=int(threads)))
        sim = cls(cfg, progress=progress)
        st = sim.state
        if ck.position.shape != st.position.shape:
            raise DrumflowError("checkpoint: position shape does not match the config's bead count")
        st.position[:] = ck.position
        st.velocity[:] = ck.velocity
        st.spin[:] = ck.spin
        st.radius[:] = ck.radius
        st.step = ck.step
        st.time = ck.time
        sim.solver.set_contacts(ck.contact_i, ck.contact_j, ck.contact_pn, ck.contact_pt)
        sim.diameter = 2.0 * st.radius.copy()
        sim.phase = ck.phase
        sim.frames_done = ck.frames_done
        sim.transient_done = ck.transient_done
        sim.rotation_start = ck.rotation_start
        sim.settle_time = ck.settle_time
        sim.fill = ck.fill
        sim.solver.outflow = int(ck.outflow)
        sim.outflow_series = list(ck.outflow_series)
        if sim.phase != "fill":
            sim.solver.omega = cfg.drum.omega
            sim._flow_geometry()
        return sim

    def summary(self) -> dict:
        """Numbers worth reporting about the run (fill, NLGS statistics, timing)."""
        s = self.solver.stats
        d_mean = float(self.diameter.mean())
        return {
            "beads": int(self.diameter.size),
            "fill": None if self.fill is None else self.fill.__dict__,
            "dt": self.config.solver.dt,
            "tolerance": self.config.solver.tolerance,
            "steps": s.steps,
            "mean_iterations": s.mean("iterations"),
            "capped_steps": s.capped,
            "mean_contacts": s.mean("contacts"),
            "mean_active_contacts": s.mean("active"),
            "last_residual": s.last_residual,
            "max_residual": s.max_residual,
            "max_overlap_over_d": s.max_overlap / d_mean,
            "mean_overlap_over_d": s.mean_overlap / d_mean,
            "settle_max_overlap_over_d": (None if self.settle_stats is None
                                          else self.settle_stats.max_overlap / d_mean),
            "wall_time_s": self.wall_time,
            **self._outflow_summary(),
        }

    def _outflow_summary(self) -> dict:
        """A silo's discharge over the recording (beads re-injected per second, and the counts at each
        frame, cumulative since the flow started); empty for other geometries."""
        if self.geometry.inflow is None:
            return {}
        series = self.outflow_series
        out = {"outflow_beads": int(self.solver.outflow), "outflow_series": list(series)}
        if len(series) >= 2:
            span = (len(series) - 1) * self.steps_per_frame * self.config.solver.dt
            out["discharge_beads_per_s"] = (series[-1] - series[0]) / span
        return out


def simulate(config: SimConfig, *, progress: bool = False, record_history: bool = False) -> Simulation:
    """Set up one run of the drum; iterate the result to get its frames.

    Parameters
    ----------
    config : SimConfig
        The run's configuration (e.g. ``preset("quick")``).
    progress : bool
        Show a progress bar while settling, in the transient and while recording.
    record_history : bool
        Keep the solver's statistics of every step in ``solver.stats.history``, one row per step:
        (step, iterations, residual, contacts, active, max overlap).

    Returns
    -------
    Simulation
        The run, not started: iterating it settles the fill, runs the transient and yields the
        recorded frames (:class:`~drumflow.types.Frame`, lab frame, SI).

    Raises
    ------
    DrumflowError
        When ``config`` is not a SimConfig.

    Examples
    --------
    >>> sim = simulate(preset("quick"))            # doctest: +SKIP
    >>> for frame in sim: ...                      # doctest: +SKIP
    """
    if not isinstance(config, SimConfig):
        raise DrumflowError(f"simulate: config must be a SimConfig, got {type(config).__name__}")
    return Simulation(config, progress=progress, record_history=record_history)


# -- progress bar -------------------------------------------------------------------------
def _bar(enabled: bool, total: int, desc: str):
    if not enabled or total <= 0:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False, dynamic_ncols=True)


def _update(bar, n: int, solver: Solver) -> None:
    if bar is None:
        return
    bar.update(n)
    s = solver.stats
    bar.set_postfix(t=f"{solver.state.time:.2f}s", it=s.last_iterations, res=f"{s.last_residual:.1e}",
                    contacts=s.last_contacts, refresh=False)


def _close(bar) -> None:
    if bar is not None:
        bar.close()
