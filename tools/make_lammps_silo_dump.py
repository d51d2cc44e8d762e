#!/usr/bin/env python3
"""Run a small 2D silo in LAMMPS and write the test data of ``drumflow import --geometry``.

This is how ``tests/data/lammps_silo/`` was made; the test suite reads the committed files and never
needs LAMMPS.  To run it again::

    .venv/bin/pip install lammps mpich
    .venv/bin/python tools/make_lammps_silo_dump.py --out tests/data/lammps_silo

The run: ``units si``, ``dimension 2``, ``atom_style sphere``, the discs and Hookean contacts of the
LAMMPS drum tools (tools/_shared/lammps.py), in a flat-bottomed silo built of four block regions,
each a wall (``fix wall/gran/region``, particles outside the block): the two side walls and the two
halves of the floor, which leave a central outlet.  A fifth block closes the outlet while the discs
settle; then it is removed and the silo discharges.  LAMMPS has no re-injection, so a plane far
below (``fix wall/gran ... yplane``, between the side walls, which go on below the floor) catches the
discs that fall out: the atoms keep their ids, as
drumflow's importer asks.  Frames are recorded while the silo discharges.  The silo plane is
LAMMPS's xy plane, gravity along -y, the outlet centred on x = 0, the floor on y = 0.

Files written into ``--out``:

- ``silo.dump.gz``: LAMMPS's ``dump custom`` (id type x y z vx vy vz radius omegaz) of the recorded
  frames, gzipped by LAMMPS, with its defaults (no ``ITEM: TIME`` or ``UNITS``);
- ``geometry.toml``: the silo's walls as drumflow's ``--geometry`` file reads them (segments in the
  silo plane, the beads on their left; the box the discs can reach; gravity);
- ``silo.json``: what the producing run had, and the discharge counted here from the atoms'
  positions, independently of drumflow: discs below the floor against time;
- ``in.silo``: the LAMMPS input deck, for the record.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _shared(name: str):
    """tools/_shared/<name>.py, loaded from its file (the scripts edit no ``sys.path``)."""
    spec = importlib.util.spec_from_file_location(f"tools_shared_{name}",
                                                  Path(__file__).resolve().with_name("_shared") / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


LMP = _shared("lammps")
D_MIN, D_MAX, AREA_DENSITY, GRAVITY = LMP.D_MIN, LMP.D_MAX, LMP.AREA_DENSITY, LMP.GRAVITY
D_MEAN = 0.5 * (D_MIN + D_MAX)
WIDTH = 24 * D_MEAN   # between the side walls (m)
OUTLET = 5 * D_MEAN   # the central outlet (m)
HEIGHT = 0.30         # the side walls' top (m)
CATCH = -0.25         # the plane that catches the discs below the outlet (m)
T = 0.02              # wall block thickness (m)


def packing(n: int, rng: np.random.Generator):
    """n disc centres on a square lattice from the floor up, lowest rows first; diameters uniform."""
    d = rng.uniform(D_MIN, D_MAX, size=n)
    s = 1.05 * D_MAX
    per_row = int((WIDTH - 0.1 * s) / s)
    rows = -(-n // per_row)
    x0 = -0.5 * per_row * s + 0.5 * s
    pts = [(x0 + i * s, 0.5 * s + 0.02 * s + j * s) for j in range(rows) for i in range(per_row)][:n]
    if pts[-1][1] + s > HEIGHT:
        raise SystemExit(f"make_lammps_silo_dump: --beads {n} does not fit below {HEIGHT} m")
    xy = np.array(pts) + rng.uniform(-0.01, 0.01, size=(n, 2)) * D_MIN
    return xy, d


def write_data(path: Path, xy, d) -> None:
    lo, hi = -0.5 * WIDTH - 2 * T, 0.5 * WIDTH + 2 * T
    lines = ["drumflow: discs in a 2D silo", "", f"{len(d)} atoms", "1 atom types", "",
             f"{lo} {hi} xlo xhi", f"{CATCH - 0.05} {HEIGHT + 0.5} ylo yhi", "-0.5 0.5 zlo zhi", "",
             "Atoms # sphere", ""]
    lines += [f"{k + 1} 1 {float(d[k])!r} 1000.0 {float(xy[k, 0])!r} {float(xy[k, 1])!r} 0.0" for k in range(len(d))]
    path.write_text("\n".join(lines) + "\n")


def geometry_toml() -> str:
    w, o = 0.5 * WIDTH, 0.5 * OUTLET
    segs = [((-w, HEIGHT), (-w, 0.0)), ((-w, 0.0), (-o, 0.0)), ((o, 0.0), (w, 0.0)), ((w, 0.0), (w, HEIGHT))]
    lines = ["# The LAMMPS silo's walls for drumflow import --geometry (docs/formats.md, section 7): SI, the",
             "# silo plane (LAMMPS x, y), each segment p0 -> p1 with the beads on its left.",
             'kind = "silo"', f"gravity = [0.0, {-GRAVITY!r}]",
             f"box = [{-w!r}, {CATCH!r}, {w!r}, {HEIGHT!r}]  # x_min, z_min, x_max, z_max: where the discs can be",
             f"segments = {json.dumps([[list(a), list(b)] for a, b in segs])}",
             "[params]", f"width = {WIDTH!r}", f"height = {HEIGHT!r}", f"outlet = {OUTLET!r}"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("tests/data/lammps_silo"))
    ap.add_argument("--beads", type=int, default=600)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--fill-time", type=float, default=0.8, help="settling with the outlet closed (s)")
    ap.add_argument("--transient-time", type=float, default=0.2, help="discharge before recording (s)")
    ap.add_argument("--record-time", type=float, default=0.8, help="time over which frames are recorded (s)")
    ap.add_argument("--frames", type=int, default=16)
    args = ap.parse_args(argv)

    LMP.reexec_with_mpich(__file__, sys.argv[1:] if argv is None else list(argv))
    from lammps import lammps

    rng = np.random.default_rng(args.seed)
    xy, d = packing(args.beads, rng)
    mass = AREA_DENSITY * math.pi * (0.5 * D_MEAN) ** 2
    cc = LMP.contact_constants(mass)
    dt = float(f"{cc['t_contact'] / 25.0:.2g}")
    every = int(round(args.record_time / dt / args.frames))
    fill_steps = int(round(args.fill_time / dt))
    transient = int(round(args.transient_time / dt))
    transient += (-(fill_steps + transient)) % every
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    dump = out / "silo.dump.gz"
    if dump.exists():
        dump.unlink()
    wall = f"hooke/history {cc['kn']!r} {cc['kt']!r} {cc['gamma_n']!r} {cc['gamma_t']!r} {cc['mu']!r} 1"
    w, o = 0.5 * WIDTH, 0.5 * OUTLET
    # the side walls go on below the floor down to the catch plane: the fallen discs pile up there
    blocks = {"left": (-w - T, -w, CATCH - T, HEIGHT), "right": (w, w + T, CATCH - T, HEIGHT),
              "floorL": (-w - T, -o, -T, 0.0), "floorR": (o, w + T, -T, 0.0), "plug": (-o, o, -T, 0.0)}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "silo.data"
        write_data(data, xy, d)
        deck = ["units si", "dimension 2", "atom_style sphere", "boundary f f p", "atom_modify map array",
                "comm_modify vel yes", f"read_data {data}", f"set group all density/disc {AREA_DENSITY!r}",
                f"pair_style gran/{wall}", "pair_coeff * *", f"neighbor {0.2 * D_MIN!r} bin", "neigh_modify delay 0",
                f"timestep {dt!r}", f"fix grav all gravity {GRAVITY!r} vector 0 -1 0", "fix integ all nve/sphere disc"]
        for name, (x0, x1, y0, y1) in blocks.items():
            deck += [f"region {name} block {x0!r} {x1!r} {y0!r} {y1!r} INF INF side out",
                     f"fix w_{name} all wall/gran/region {wall} region {name}"]
        deck += [f"fix catch all wall/gran {wall} yplane {CATCH!r} NULL", "fix e2d all enforce2d", "thermo 5000",
                 f"run {fill_steps}", "# the outlet opens", "unfix w_plug", f"run {transient}",
                 f"dump trj all custom {every} {dump} id type x y z vx vy vz radius omegaz",
                 f"# then {args.frames} times: run {every} (the state is read between runs)"]
        (out / "in.silo").write_text("\n".join(deck) + "\n")
        t0 = time.perf_counter()
        lmp = lammps(cmdargs=["-log", str(Path(tmp) / "log.lammps"), "-screen", "none"])
        version = lmp.version()
        for cmd in deck:
            if not cmd.startswith("#"):
                lmp.command(cmd)
        below, steps = [], []
        for k in range(args.frames + 1):
            lmp.command(f"run {every} pre no post no" if k else "run 0 post no")
            n = lmp.get_natoms()
            y = np.array(lmp.numpy.extract_atom("x")[:n, 1])
            below.append(int((y < 0.0).sum()))
            steps.append(int(lmp.get_thermo("step")))
        lmp.close()
        wall_s = time.perf_counter() - t0
    rate = (below[-1] - below[0]) / ((steps[-1] - steps[0]) * dt)
    (out / "geometry.toml").write_text(geometry_toml())
    summary = {"producer": f"LAMMPS {version} (PyPI package lammps), tools/make_lammps_silo_dump.py",
               "seed": args.seed, "beads": int(args.beads),
               "diameter_m": {"min": float(d.min()), "max": float(d.max()), "mean": float(d.mean())},
               "timestep_s": dt, "silo": {"width_m": WIDTH, "outlet_m": OUTLET, "height_m": HEIGHT, "plane": "xy",
                                          "gravity_m_s2": GRAVITY, "catch_plane_m": CATCH},
               "contacts": {k: float(v) for k, v in cc.items()}, "area_density_kg_m2": AREA_DENSITY,
               "first_recorded_step": steps[0], "frames": len(steps), "every": every,
               "below_floor_per_frame": below, "discharge_beads_per_s": rate, "wall_time_s": wall_s}
    (out / "silo.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out}: {len(steps)} frames, {below[-1] - below[0]} discs discharged while recording "
          f"({rate:.0f} per s), {wall_s:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
