"""Soak run: the quick drum for N turns at a given speed, every frame checked against invariants.

    python studies/soak.py --turns 10 --rpm 15 --json soak_15rpm.json
    python studies/soak.py --turns 10 --rpm 2 --json soak_2rpm.json

The drum settles, then turns ``--turns`` times (no separate transient) while ``--frames-per-turn``
frames per turn are recorded; each frame is checked, in memory:

- finite: every position, velocity and spin is a finite number;
- contained: every bead inside the drum, its edge at most ``--overlap-bound`` mean diameters
  beyond the wall;
- overlap: no two beads overlapping by more than ``--overlap-bound`` mean diameters
  (NSCD keeps overlaps near the contact tolerance, far below that);
- energy: the kinetic energy (translation + rotation, J per metre of thickness) at most
  ``M ((|omega| R)^2 + 4 g R)``: every bead moving at the wall's speed plus what a fall through
  the whole drum diameter gives, which a driven, dissipative pile cannot exceed.

The solver's own guard (drumflow.sim.SimulationDiverged, where this version has it) stopping
the run counts as a failure too.  Writes a JSON result (``--json``, else standard output) and
exits with status 0 when every check held on every frame, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=float, default=10.0, help="drum turns to run (after settling)")
    ap.add_argument("--rpm", type=float, default=15.0, help="drum speed (rpm, + counter-clockwise)")
    ap.add_argument("--frames-per-turn", type=int, default=20, help="frames checked per turn")
    ap.add_argument("--preset", choices=["quick", "paper"], default="quick")
    ap.add_argument("--config", type=Path, help="TOML file on top of the preset")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override, e.g. --set solver.dt=0.002 (repeatable)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads")
    ap.add_argument("--overlap-bound", type=float, default=0.1,
                    help="largest bead-bead or bead-wall overlap allowed, in mean diameters (default 0.1)")
    ap.add_argument("--json", type=Path, help="write the result here (default: standard output)")
    return ap.parse_args(argv)


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def soak_config(args):
    from drumflow.sim import load_config, with_overrides

    cfg = load_config(args.config, preset_name=args.preset)
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"soak: --set {item!r} is not KEY=VALUE")
        overrides[key.strip()] = _value(value.strip())
    frames = max(1, int(round(args.turns * args.frames_per_turn)))
    return with_overrides(cfg, **overrides, **{
        "drum.rpm": args.rpm, "solver.threads": args.threads, "protocol.transient_turns": 0.0,
        "protocol.record_turns": args.turns, "protocol.frames": frames})


class Checks:
    """The invariants, frame by frame; keeps the worst value and the first frame that broke each."""

    def __init__(self, sim, overlap_bound: float):
        st = sim.state
        self.R = sim.drum.radius
        self.center = np.asarray(sim.drum.center, dtype=float)
        self.radius = st.radius.copy()
        self.d_mean = float(2.0 * self.radius.mean())
        self.mass = st.mass.copy()
        self.inertia = st.inertia.copy()
        self.bound = overlap_bound * self.d_mean
        g = sim.config.gravity
        self.energy_bound = float(self.mass.sum() * ((abs(sim.drum.omega) * self.R) ** 2 + 4.0 * g * self.R))
        self.tree_radius = 2.0 * float(self.radius.max())
        self.worst = {"finite": 0, "wall_overlap_over_d": -math.inf, "max_overlap_over_d": 0.0,
                      "kinetic_energy_J_per_m": 0.0}
        self.first_bad = {"finite": None, "contained": None, "overlap": None, "energy": None}
        self.frames = 0

    def _bad(self, name, k):
        if self.first_bad[name] is None:
            self.first_bad[name] = k

    def frame(self, k: int, frame) -> None:
        self.frames += 1
        pos, vel, spin = frame.position, frame.velocity, frame.angular_velocity
        if not (np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(spin).all()):
            self.worst["finite"] += 1
            self._bad("finite", k)
            return
        edge = np.hypot(pos[:, 0] - self.center[0], pos[:, 1] - self.center[1]) + self.radius
        wall = float((edge - self.R).max())
        self.worst["wall_overlap_over_d"] = max(self.worst["wall_overlap_over_d"], wall / self.d_mean)
        if wall > self.bound:
            self._bad("contained", k)
        pairs = cKDTree(pos).query_pairs(self.tree_radius, output_type="ndarray")
        if pairs.size:
            i, j = pairs[:, 0], pairs[:, 1]
            gap = np.hypot(*(pos[i] - pos[j]).T) - self.radius[i] - self.radius[j]
            over = float(max(0.0, -gap.min()))
            self.worst["max_overlap_over_d"] = max(self.worst["max_overlap_over_d"], over / self.d_mean)
            if over > self.bound:
                self._bad("overlap", k)
        ke = float(0.5 * (self.mass * (vel ** 2).sum(axis=1)).sum() + 0.5 * (self.inertia * spin ** 2).sum())
        self.worst["kinetic_energy_J_per_m"] = max(self.worst["kinetic_energy_J_per_m"], ke)
        if ke > self.energy_bound:
            self._bad("energy", k)

    @property
    def ok(self) -> bool:
        return all(v is None for v in self.first_bad.values())


def soak(args) -> dict:
    from drumflow import sim as sim_module
    from drumflow.sim import simulate

    cfg = soak_config(args)
    diverged = getattr(sim_module, "SimulationDiverged", None)
    errors = (diverged,) if isinstance(diverged, type) else ()
    t0 = time.perf_counter()
    sim = simulate(cfg)
    stopped = None
    checks = None
    try:
        sim.settle()
        checks = Checks(sim, args.overlap_bound)
        for k, frame in enumerate(sim):
            checks.frame(k, frame)
    except errors as exc:
        stopped = " ".join(str(exc).split())
    if checks is None:
        checks = Checks(sim, args.overlap_bound)
    summary = sim.summary()
    result = {
        "ok": checks.ok and stopped is None,
        "turns": args.turns, "rpm": args.rpm, "frames_expected": cfg.protocol.frames,
        "frames_checked": checks.frames, "simulated_time_s": float(sim.state.time),
        "wall_time_s": time.perf_counter() - t0,
        "guard_stopped": stopped,
        "first_bad_frame": checks.first_bad,
        "worst": {k: (v if math.isfinite(v) else None) for k, v in checks.worst.items()},
        "bounds": {"overlap_over_d": args.overlap_bound, "wall_overlap_over_d": args.overlap_bound,
                   "kinetic_energy_J_per_m": checks.energy_bound},
        "beads": int(sim.diameter.size),
        "solver": {k: summary[k] for k in ("steps", "mean_iterations", "capped_steps", "max_overlap_over_d",
                                           "mean_overlap_over_d") if k in summary},
        "config": json.loads(cfg.to_json()),
    }
    if result["frames_checked"] != cfg.protocol.frames and stopped is None:
        result["ok"] = False
    return result


def main(argv=None) -> int:
    args = parse_args(argv)
    result = soak(args)
    text = json.dumps(result, indent=1, allow_nan=False, default=float)
    if args.json:
        args.json.write_text(text + "\n")
    else:
        print(text)
    state = "held" if result["ok"] else "FAILED"
    wall = result["worst"]["wall_overlap_over_d"]
    print(f"soak {args.turns:g} turns at {args.rpm:g} rpm, {result['frames_checked']} frames: invariants {state}; "
          f"worst overlap {result['worst']['max_overlap_over_d']:.3g} d, "
          f"wall {'-' if wall is None else format(wall, '.3g')} d, "
          f"kinetic energy {result['worst']['kinetic_energy_J_per_m']:.3g} "
          f"of {result['bounds']['kinetic_energy_J_per_m']:.3g} J/m"
          + (f"; the solver's guard stopped it: {result['guard_stopped']}" if result["guard_stopped"] else ""),
          file=sys.stderr)
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
