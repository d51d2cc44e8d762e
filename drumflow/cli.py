"""The ``drumflow`` command line: a thin layer over the Python API (docs/formats.md, section 8).

Errors a user can fix (bad config, missing file, existing output) print one
line naming the file, key or value at fault and exit with status 2.

Per verb: its parser, the mapping of its flags to API arguments, and its handler; the VERBS
table joins them. Every flag's name lives in this module, and the API never names one.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._version import __version__
from .types import DrumflowError, rpm_to_rad_s

__all__ = ["main"]


def _add_sim_options(p: argparse.ArgumentParser, *, speeds: bool = False) -> None:
    p.add_argument("--preset", choices=["quick", "paper", "silo", "incline"], default=None,
                   help="base configuration (default: paper; silo and incline: the other flows)")
    p.add_argument("--config", type=Path, help="TOML file on top of the preset")
    if speeds:
        p.add_argument("--rpm", "--speeds", dest="speeds", type=float, nargs="+", default=None,
                       help="drum speeds (rpm, + counter-clockwise)")
    else:
        p.add_argument("--rpm", type=float, help="drum speed (rpm, + counter-clockwise)")
    p.add_argument("--seed", type=int, help="random seed of the packing")
    p.add_argument("--dt", type=float, help="time step (s)")
    p.add_argument("--tolerance", type=float, help="NLGS tolerance")
    p.add_argument("--rotations", type=float, help="transient turns before recording")
    p.add_argument("--record-turns", type=float, help="turns over which frames are recorded")
    p.add_argument("--frames", type=int, help="frames to record")
    p.add_argument("--threads", type=int, help="numba threads")


def _add_analysis_options(p: argparse.ArgumentParser) -> None:
    """The coarse-graining options; analyze, sweep and reproduce take the same ones."""
    p.add_argument("--theta", type=float, default=None, help="free-surface slope (deg); measured if omitted")
    p.add_argument("--threshold", type=float, default=0.2, help="flowing phase: vx > threshold (sqrt(g d))")
    p.add_argument("--cell", type=float, default=1.0, help="cell side (units of d)")
    p.add_argument("--temperature", choices=["paper", "local"], default="paper",
                   help="paper: cell mean velocity subtracted; local: mean velocity interpolated at the bead")
    p.add_argument("--velocity", choices=["end", "step_mean"], default="end",
                   help="bead velocity of a frame: end of the time step, or displacement over the step / dt")
    p.add_argument("--time-blocks", type=int, default=20, metavar="N",
                   help="one trajectory: error bars from a jackknife over N consecutive blocks of its frames "
                        "(0: none); several: over the trajectories")


EXIT_CLOSURE_INCOMPLETE = 3  # docs/formats.md, section 8


def _add_closure_options(p: argparse.ArgumentParser) -> None:
    """The closure's options (drumflow.closure.ClosureOptions; defaults there and in docs/method.md)."""
    g = p.add_argument_group("closure options")
    g.add_argument("--eos-surface", type=float, metavar="D", help="EOS cells at least D below the free surface (d)")
    g.add_argument("--eos-wall", type=float, metavar="D", help="EOS cells at least D from the wall (d)")
    g.add_argument("--eos-min-count", type=int, metavar="N", help="EOS cells with at least N samples")
    g.add_argument("--eos-min-cells", type=int, metavar="N", help="fewest cells the EOS fit accepts")
    g.add_argument("--eos-weights", choices=["count", "equal"], help="EOS weights: samples per cell, or equal")
    g.add_argument("--eos-cells", choices=["pile", "flowing"],
                   help="EOS cells: every pile cell past the bands (default), or the flowing phase only")
    g.add_argument("--bins", type=int, metavar="N", help="logarithmic psi bins for F and G")
    g.add_argument("--psi-range", type=float, nargs=2, metavar=("LO", "HI"), help="psi range of the bins (d sqrt(g d))")
    g.add_argument("--psi-lo-quantile", type=float, metavar="Q", help="lowest bin edge: this quantile of psi > 0")
    g.add_argument("--smoothing", type=float, metavar="LAM", help="penalty of the smoothing splines (default: GCV)")
    g.add_argument("--min-bin-cells", type=int, metavar="N",
                   help="bins with fewer cells are left out of the smooth fits")
    g.add_argument("--threshold", type=float, metavar="X", help="phase threshold: flowing where vx > X (sqrt(g d)); "
                                                                "default: the file's")
    g.add_argument("--representations", nargs="+", choices=["spline", "forms", "logspline"], metavar="R",
                   help="smooth F and G for the 2D check, first reported (default: spline forms)")
    g.add_argument("--tol", type=float, metavar="X", help="2D check: converged when relative residual <= X")
    g.add_argument("--max-iter", type=int, metavar="N", help="2D check: at most N solver steps")
    g.add_argument("--no-2d", action="store_true", help="skip the 2D consistency check")


def _closure_options(args) -> dict:
    opts = {"eos_surface_d": args.eos_surface, "eos_wall_d": args.eos_wall, "eos_min_count": args.eos_min_count,
            "eos_min_cells": args.eos_min_cells, "eos_weights": args.eos_weights,
            "eos_cells": args.eos_cells, "n_bins": args.bins,
            "psi_range": args.psi_range, "psi_lo_quantile": args.psi_lo_quantile, "smoothing": args.smoothing,
            "min_bin_cells": args.min_bin_cells, "threshold": args.threshold,
            "representations": args.representations, "tol": args.tol, "max_iter": args.max_iter}
    opts = {k: v for k, v in opts.items() if v is not None}
    if args.no_2d:
        opts["solve_2d"] = False
    return opts


def _add_sweep_options(p: argparse.ArgumentParser) -> None:
    """The options of sweep and reproduce (the same ones)."""
    _add_sim_options(p, speeds=True)
    p.add_argument("--runs", type=int, default=None, help="independent packings per speed")
    p.add_argument("--set", action="append", nargs="+", metavar="KEY=V1,V2", default=None,
                   help="vary a configuration key over these values (repeatable: crossed); several KEY=VALUES "
                        "in one --set move together (one value is repeated), e.g. --set beads.d_min=0.003,0.006 "
                        "beads.d_max=0.0036,0.0072 beads.fill=0.38735 (docs/formats.md, section 6)")
    p.add_argument("--out", required=True, type=Path)
    _add_analysis_options(p)
    p.add_argument("--workers", type=int, default=None, help="local dask workers")
    p.add_argument("--scheduler", default=None, help="address of a running dask scheduler")
    p.add_argument("--force", action="store_true")


def _study(args):
    """(speeds, runs, axes) of sweep/reproduce: the options, over the --config file's [study] table."""
    from .paper import SPEEDS
    from .sim.config import read_toml
    from .sweep import parse_set, study_table

    speeds, runs, axes = None, None, []
    if args.config is not None:
        table = read_toml(args.config).get("study")
        if table is not None:
            speeds, runs, axes = study_table(table, str(args.config))
    axes += [parse_set(items) for items in args.set or []]
    # quick, silo and incline: one run (the silo and incline do not turn: their one "speed" is unused)
    quick = (args.preset or "paper") in ("quick", "silo", "incline")
    speeds = list(args.speeds or speeds or ([6.0] if quick else SPEEDS))
    runs = args.runs if args.runs is not None else runs if runs is not None else (1 if quick else 20)
    return speeds, runs, axes


def _reproduce_lines(result: dict, out: Path) -> str:
    """What reproduce found, in a few lines: per speed (and study point) K (both cell selections), nu* and the
    slope, with the error bars of summary.json, and where to look (the JSON is in sweep.json)."""
    summary = json.loads((Path(result["report"]) / "summary.json").read_text())
    def pm(u, name, digits):
        q = u.get(name) or {}
        v, e = q.get("value"), q.get("error")
        if v is None:
            return "-"
        return f"{v:.{digits}f}" + (f" +- {e:.{digits}f}" if e is not None else "")

    lines = []
    for d in summary["speeds"]:
        u = d.get("uncertainty", {})
        kind = d.get("geometry_kind", "drum")
        where = (f"{d['omega_rpm']:g} rpm" if kind == "drum" else kind) + (f", {d['point']}" if d.get("point") else "")
        lines.append(f"{where}: K = {pm(u, 'K_pile', 2)} (pile cells), {pm(u, 'K_flowing', 2)} (flowing); "
                     f"nu* = {pm(u, 'nu_star', 4)}; slope = {pm(u, 'slope_deg', 2)} deg")
    lines.append(f"open {result['report']}/report.html (numbers: summary.json there; what ran: {out}/sweep.json)")
    return "\n".join(lines)


def _analysis(args):
    from .pipeline import AnalysisOptions

    return AnalysisOptions(theta_deg=args.theta, threshold=args.threshold, cell=args.cell,
                           temperature=args.temperature, velocity=args.velocity, time_blocks=args.time_blocks)


def _config(args, allow_study: bool = False):
    from .sim import load_config, with_overrides

    cfg = load_config(args.config, preset_name=args.preset, allow_study=allow_study)
    return with_overrides(
        cfg,
        **{
            "drum.rpm": getattr(args, "rpm", None),
            "seed": args.seed,
            "solver.dt": args.dt,
            "solver.tolerance": args.tolerance,
            "solver.threads": args.threads,
            "protocol.transient_turns": args.rotations,
            "protocol.record_turns": args.record_turns,
            "protocol.frames": args.frames,
        },
    )


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors in one line, like drumflow's own (docs/formats.md, section 8)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())} (see {self.prog} --help)\n")


def _resume_config(args):
    """simulate --resume without configuration options: the one the file was started with (--threads applied).

    None with --force when the file holds none (then the options given start a new run)."""
    from .io import read_run_config
    from .sim import with_overrides
    from .sim.config import config_from_dict

    try:
        stored, _ = read_run_config(args.out)
    except DrumflowError:
        if args.force:
            return None
        raise
    if not stored and args.force:
        return None
    if not stored:
        raise DrumflowError(f"{args.out}: holds no configuration to resume with (not written by drumflow simulate); "
                            "use --force to start a new run")
    data = json.loads(stored)  # read_run_config refused a stored config that does not parse
    return with_overrides(config_from_dict(data, stored=True), **{"solver.threads": args.threads})


_SIM_OPTIONS = ("preset", "config", "rpm", "seed", "dt", "tolerance", "rotations", "record_turns", "frames")


def _add_simulate(sub) -> None:
    """drumflow simulate: one run of the drum protocol into an H5MD file."""
    p = sub.add_parser("simulate", help="simulate one run of the drum into an H5MD file")
    _add_sim_options(p)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--no-progress", action="store_true")


def _add_analyze(sub) -> None:
    """drumflow analyze: trajectories -> fields and closure (NetCDF)."""
    p = sub.add_parser("analyze", help="coarse-grain trajectories and run the closure into a NetCDF file")
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", required=True, type=Path)
    _add_analysis_options(p)
    p.add_argument("--force", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--require-closure", action="store_true",
                   help=f"exit with status {EXIT_CLOSURE_INCOMPLETE} (the file still written) when a closure step "
                        "is not done")


def _add_closure(sub) -> None:
    """drumflow closure: the closure again on a fields file."""
    p = sub.add_parser("closure", help="run the closure again on a fields file (no trajectories needed)",
                       description="Rerun the closure (EOS, F and G, collapse, 1D forms, 2D check) on the fields "
                                   "of a NetCDF file written by analyze (docs/method.md).")
    p.add_argument("fields", type=Path)
    p.add_argument("--out", type=Path, default=None, help="new fields file (default: replace FIELDS, needs --force)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--require-closure", action="store_true",
                   help=f"exit with status {EXIT_CLOSURE_INCOMPLETE} (the file still written) when a step is not done")
    _add_closure_options(p)


def _add_report(sub) -> None:
    """drumflow report: figures, summary.json and report.html."""
    p = sub.add_parser("report", help="figures, summary.json and report.html from fields files")
    p.add_argument("fields", nargs="+", type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--formats", nargs="+", choices=["png", "pdf", "svg"], default=["png", "pdf"],
                   help="figure formats (default: png pdf)")
    p.add_argument("--force", action="store_true")


def _add_sweeps(sub) -> None:
    """drumflow sweep, reproduce (one set of options) and slurm-sweep."""
    for verb, text in (("sweep", "speeds x packings (x any configuration keys), simulated and coarse-grained "
                                 "(dask)"),
                       ("reproduce", "sweep + analyze + report: the paper's results")):
        p = sub.add_parser(verb, help=text)
        _add_sweep_options(p)
        if verb == "reproduce":
            p.add_argument("--formats", nargs="+", choices=["png", "pdf", "svg"], default=["png", "pdf"],
                           help="the report's figure formats (default: png pdf)")
    _add_slurm_sweep_options(sub.add_parser(
        "slurm-sweep", help="sweep or reproduce on a SLURM cluster: SLURM jobs of one dask worker each",
        description="Run drumflow sweep or reproduce on SLURM jobs that each start one dask worker (dask-jobqueue: "
                    "pip install 'drumflow[cluster]'), from a process that stays up for the whole sweep; --out on a "
                    "filesystem every node sees (docs/cluster.md)."))


def _add_import(sub) -> None:
    """drumflow import: another code's trajectory into drumflow's H5MD layout."""
    p = sub.add_parser("import",
                       help="convert LAMMPS/LIGGGHTS dumps, a CSV, VTK particle files or another tool's H5MD into an "
                            "H5MD trajectory",
                       description="Convert another code's trajectory into drumflow's H5MD layout (docs/formats.md).")
    p.add_argument("source", type=Path, nargs="+", help="the file(s), .gz allowed; several dump or CSV files are "
                                                        "read in the order given")
    fmt = p.add_argument("--format", required=True,
                         help="vtk: .vtu/.vtp/.vtm/.vtk files or one .pvd, as LIGGGHTS, Yade, LMGC90 and MercuryDPM "
                              "write them; lmgc90: LMGC90's OUTBOX/DOF.OUT.* files, with --bodies (docs/formats.md, "
                              "section 7)")
    fmt.choices = _ImportFormats()  # after add_argument, which would read them
    p.add_argument("--out", required=True, type=Path)
    g = p.add_argument_group("the drum (lab frame of the drum plane, x right, z up); an LMGC90 run whose BODIES.DAT "
                             "holds an xKSID drum gives it, and what is given must agree")
    g.add_argument("--drum-radius", type=float, metavar="R", help="drum inner radius (m); needed but for h5md files "
                                                                  "that carry /parameters/drum and LMGC90 drums")
    g.add_argument("--drum-center", type=float, nargs=2, metavar=("X", "Z"),
                   help="drum centre in the drum plane (m; default 0 0)")
    g.add_argument("--omega", type=float, metavar="W", help="drum angular velocity (rad/s, + counter-clockwise)")
    g.add_argument("--rpm", type=float, metavar="X", help="drum speed (rpm, + counter-clockwise), instead of --omega")
    g.add_argument("--gravity", type=float, metavar="G", help="|g| (m/s^2), along -z (default 9.81; LMGC90: its "
                                                              "BULK_BEHAV.DAT)")
    g.add_argument("--geometry", type=Path, metavar="FILE",
                   help="another flow than a drum: a TOML or JSON file of its walls in the drum plane (kind silo or "
                        "incline, box, gravity, segments; docs/formats.md, section 7), instead of the drum options")
    g = p.add_argument_group("reading the source")
    g.add_argument("--timestep", type=float, metavar="S", help="lammps/liggghts: the LAMMPS timestep, in the dump's "
                   "time units; time = step x S for frames without ITEM: TIME (LAMMPS's default); vtk: time = S x "
                   "the number in each file's name (over any time the files give)")
    g.add_argument("--units", metavar="NAME", help="lammps/liggghts: the dump's unit style si|cgs|micro|nano "
                   "(default: its ITEM: UNITS, else si); csv, vtk: si|mm|cgs|micro|nano (default si)")
    g.add_argument("--first-step", type=int, metavar="N", help="skip the frames before step N (e.g. the filling phase)")
    g.add_argument("--from-time", type=float, metavar="T", help="skip the frames before time T (s; e.g. an LMGC90 "
                                                                "drum's spin-up, or the insertion of a LIGGGHTS run)")
    g.add_argument("--plane", metavar="AB", help="lammps/liggghts/h5md/vtk: the two source axes of the drum plane, "
                   "xz|xy|yz (default for dumps: the two that vary when the third is constant, as in a 2D LAMMPS "
                   "run, else xz; 3D h5md files need it)")
    g.add_argument("--columns", metavar="FIELD=NAME,...", help="csv: the file's column names for drumflow's fields "
                   "frame,time,id,x,z,vx,vz,diameter|radius,omega,step (default: those names); vtk: the point "
                   "arrays for id,velocity,radius|diameter,omega (default: each code's names)")
    g.add_argument("--bodies", type=Path, metavar="FILE", help="lmgc90 (needed), vtk: an LMGC90 run's "
                   "DATBOX/BODIES.DAT: the radii and reference positions its output files lack, its xKSID drum "
                   "(with DRV_DOF.DAT and BULK_BEHAV.DAT beside it) and its walls (left out, listed)")
    g.add_argument("--group", metavar="NAME", help="h5md: the /particles group (default: beads, or the only one)")
    g.add_argument("--diameter", type=float, metavar="D", help="h5md: bead diameter (m) when the file has none")
    g.add_argument("--stress-compute", metavar="ID", help="lammps: the compute stress/atom whose columns c_ID[k] "
                   "become the beads' contact stress (default: the first of S, stress, stress_atom, peratom in "
                   "the dump; docs/formats.md, section 7)")
    g.add_argument("--bead-density", type=float, metavar="KG_M3", help="lammps: the beads' density for the stress "
                   "fields (default: m / (pi r^2) of the dump's mass column, per unit thickness)")
    p.add_argument("--force", action="store_true", help="replace an existing output")


def _add_config(sub) -> None:
    """drumflow config: the commented configuration of a preset."""
    p = sub.add_parser("config", help="print the full, commented simulation configuration (TOML) of a preset",
                       description="Print every simulation key with its unit, meaning and allowed range, as TOML: "
                                   "drumflow config --preset paper > my.toml, edit, then --config my.toml.")
    _add_sim_options(p)


def _add_export_vtk(sub) -> None:
    """drumflow export-vtk: ParaView files of a trajectory or fields file."""
    p = sub.add_parser("export-vtk", help="ParaView time series from a trajectory or fields file")
    p.add_argument("source", type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--force", action="store_true")


_VERB_PARSERS = (_add_simulate, _add_analyze, _add_closure, _add_report, _add_sweeps, _add_import, _add_config,
                 _add_export_vtk)


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="drumflow", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"drumflow {__version__}")
    sub = ap.add_subparsers(dest="verb", required=True, metavar="VERB")
    for add in _VERB_PARSERS:
        add(sub)
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _dispatch(args)
    except DrumflowError as exc:
        print(f"drumflow {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"drumflow {args.verb}: interrupted; completed work is kept "
              "(simulate/sweep: rerun with --resume / the same command to continue)", file=sys.stderr)
        return 130


def _simulate(args) -> int:
    from . import pipeline

    cfg = None
    if args.resume and args.out.exists() and all(getattr(args, k) is None for k in _SIM_OPTIONS):
        cfg = _resume_config(args)  # continue it as it was started
    if cfg is None:
        cfg = _config(args)  # with options: they must be the ones it was started with
    summary = pipeline.simulate_to_file(cfg, args.out, force=args.force, resume=args.resume,
                                        progress=not args.no_progress)
    print(json.dumps(summary, indent=1))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _rheology_line(fields, result) -> str:
    """One line: the mu(I) fit and the three predictions' static errors, or why there is no rheology."""
    r = result.rheology
    if r is None or not r.measured:
        why = r.reason if r is not None else str(fields.attrs.get("stress", "absent"))
        return f"rheology: not measured ({why})"
    return (f"rheology: mu = {r.mu_1:.3f} +- {r.mu_1_err:.3f} + ({r.b:.2f} +- {r.b_err:.2f}) I (tan theta = "
            f"{r.tan_theta:.3f}; Jop mu_s = {r.mu_s:.3f} +- {r.mu_s_err:.3f}), nu_max = {r.nu_max:.3f} +- "
            f"{r.nu_max_err:.3f}, A = {r.A:.2f} +- {r.A_err:.2f}; creep {r.creep_fraction:.2f} of the static cells; "
            f"shear rate error static local {r.shear_rate_rel_L2_local_static:.2f}, nonlocal "
            f"{r.shear_rate_rel_L2_nonlocal_static:.2f}, closure {r.shear_rate_rel_L2_closure_static:.2f}")


def _analyze(args) -> int:
    """analyze and closure: the fields and their closure, one line of numbers; exit 3 when the closure
    was required and is incomplete (docs/formats.md, section 8)."""
    from . import pipeline

    warn = lambda msg: print(f"drumflow {args.verb}: {msg}", file=sys.stderr)  # noqa: E731
    try:
        if args.verb == "analyze":
            fields, result = pipeline.analyze_files(args.runs, args.out, _analysis(args), force=args.force,
                                                    progress=not args.no_progress,
                                                    require_closure=args.require_closure, log=warn)
        else:
            fields, result = pipeline.closure_file(args.fields, args.out, _closure_options(args), force=args.force,
                                                   require_closure=args.require_closure, log=warn)
    except pipeline.ClosureIncomplete as exc:
        print(f"drumflow {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_CLOSURE_INCOMPLETE
    print(f"theta = {fields.theta_deg:.2f} deg, K = {result.K:.3f} +- {result.K_err:.3f}, "
          f"nu* = {result.nu_star:.4f} +- {result.nu_star_err:.4f}, R2_F = {result.R2_F:.3f}, "
          f"R2_G = {result.R2_G:.3f}")
    print(_rheology_line(fields, result))
    print(f"wrote {args.out or args.fields}", file=sys.stderr)
    return 0


def _report(args) -> int:
    from . import pipeline

    written = pipeline.report_files(args.fields, args.out, force=args.force, formats=tuple(args.formats))
    print(f"wrote {len(written['files'])} files into {args.out} (open {written['html']})", file=sys.stderr)
    return 0


def _sweep(args) -> int:
    """sweep and reproduce (which adds the report and prints a few lines instead of the sweep's record)."""
    from .sweep import run_sweep

    cfg = _config(args, allow_study=True)
    speeds, runs, axes = _study(args)
    result = run_sweep(cfg, speeds, runs, args.out, workers=args.workers, scheduler=args.scheduler,
                       force=args.force, analyze=True, report=args.verb == "reproduce",
                       analysis=_analysis(args), axes=axes,
                       report_formats=tuple(getattr(args, "formats", ("png", "pdf"))))
    if args.verb == "sweep":
        print(json.dumps(result, indent=1, default=str))
    else:
        print(_reproduce_lines(result, args.out))
    return 0


def _add_slurm_sweep_options(p: argparse.ArgumentParser) -> None:
    """slurm-sweep's options: what to sweep (forwarded to sweep or reproduce) and the jobs (drumflow.sweep.slurm)."""
    p.add_argument("--verb", dest="sweep_verb", choices=["sweep", "reproduce"], default="reproduce",
                   help="reproduce = sweep + analyze + report (default)")
    p.add_argument("--preset", choices=["quick", "paper", "silo", "incline"], default=None,
                   help="base configuration (default: paper; silo and incline: the other flows)")
    p.add_argument("--config", type=Path, help="TOML file on top of the preset (drumflow config --preset paper)")
    p.add_argument("--rpm", type=float, nargs="+", default=None, help="drum speeds (rpm)")
    p.add_argument("--runs", type=int, default=None, help="independent packings per speed")
    p.add_argument("--set", action="append", nargs="+", metavar="KEY=V1,V2", default=None,
                   help="vary a configuration key, as for drumflow sweep --set (repeatable; docs/formats.md, "
                        "section 6)")
    p.add_argument("--out", type=Path, help="sweep directory, on a filesystem every node sees")
    p.add_argument("--force", action="store_true", help="restart every member")
    g = p.add_argument_group("SLURM jobs (one dask worker each)")
    g.add_argument("--jobs", type=int, default=20, help="SLURM jobs (workers) to keep running (default 20)")
    g.add_argument("--cpus", type=int, default=2, help="CPUs per job: the numba threads of its member (default 2)")
    g.add_argument("--memory", default="4GB", help="memory per job (default 4GB)")
    g.add_argument("--walltime", default="24:00:00", help="time limit per job (default 24:00:00)")
    g.add_argument("--queue", help="SLURM partition (-p)")
    g.add_argument("--account", help="SLURM account (-A)")
    g.add_argument("--prologue", action="append", default=[], metavar="LINE",
                   help="shell line run before the worker starts (repeatable), e.g. module load, venv activate")
    g.add_argument("--sbatch", action="append", default=[], metavar="OPTION",
                   help="extra #SBATCH option (repeatable), e.g. --sbatch=--qos=long")
    g.add_argument("--interface", help="network interface the workers reach the scheduler on (e.g. ib0)")
    g.add_argument("--host", help="address the scheduler listens on (instead of --interface)")
    g.add_argument("--logs", type=Path, help="folder for the jobs' stdout/stderr (default OUT/slurm-logs)")
    p.add_argument("--print-job-script", action="store_true",
                   help="print the job script that would be submitted, start nothing on SLURM")


def _slurm_sweep(args) -> int:
    """slurm-sweep: the scheduler here, SLURM jobs as its workers, then sweep or reproduce on them."""
    import shlex

    from .sweep import slurm

    jobs = slurm.SlurmJobs(jobs=args.jobs, cpus=args.cpus, memory=args.memory, walltime=args.walltime,
                           queue=args.queue, account=args.account, prologue=tuple(args.prologue),
                           sbatch=tuple(args.sbatch), interface=args.interface, host=args.host, logs=args.logs)
    if args.print_job_script:
        print(slurm.job_script(jobs, args.out))
        return 0
    if args.out is None:
        raise DrumflowError("--out DIR is required (a folder every node sees)")
    argv = slurm.sweep_argv(args.sweep_verb, args.out, preset=args.preset, config=args.config, rpm=args.rpm,
                            runs=args.runs, sets=args.set or (), force=args.force)
    with slurm.slurm_scheduler(jobs, args.out) as address:
        argv += ["--scheduler", address]
        print("drumflow " + shlex.join(argv), file=sys.stderr)
        return main(argv)


# --------------------------------------------------------------------------- drumflow import

class _ImportFormats:
    """The ``--format`` choices, drumflow.io.importers.IMPORT_FORMATS, read when argparse first needs them
    (in ``drumflow import``'s help and parsing), so that building the parser does not load drumflow.io."""

    def _names(self) -> tuple[str, ...]:
        from .io.importers.formats import IMPORT_FORMATS

        return IMPORT_FORMATS

    def __iter__(self):
        return iter(self._names())

    def __contains__(self, name) -> bool:
        return name in self._names()

    def __len__(self) -> int:
        return len(self._names())


# The flags of the importers' keywords that are not --<keyword with dashes> (drumflow.io._options.Option)
_IMPORT_FLAGS = {"fmt": "--format", "drum.radius": "--drum-radius", "drum.center": "--drum-center",
                 "drum": "--drum-radius R with --drum-center X Z, --omega W or --rpm X, --gravity G"}


def _flag(keyword: str) -> str:
    """The ``drumflow import`` flag of an importer keyword (``first_step`` -> ``--first-step``)."""
    return _IMPORT_FLAGS.get(keyword, "--" + keyword.replace("_", "-"))


def _import_options(fmt: str, **given) -> dict:
    """The importer keywords for ``drumflow import --format fmt`` from its flags (None = not given).

    A flag that the format does not take is refused with a one-line error
    naming the flag and the formats that take it.
    """
    from .io.importers.formats import FORMATS, IMPORT_FORMATS, find_format

    key = str(fmt).lower()
    form = find_format(key, hidden=False)  # the options each format takes (the rest are refused, naming the flag)
    if form is None:
        raise DrumflowError(f"--format {fmt!r} is unknown: allowed {', '.join(IMPORT_FORMATS)}")
    options = {}
    for name, value in given.items():
        if value is None:
            continue
        if name not in form.options:
            takers = [n for f in FORMATS if name in f.options for n in f.names]
            raise DrumflowError(f"{_flag(name)} does not apply to --format {key} "
                                f"(it is for --format {'|'.join(takers)})")
        options[name] = value
    return options


def _import_drum(fmt: str, *, radius, center, omega, rpm, gravity, from_files: bool = False):
    """The drum of ``drumflow import`` from --drum-radius (m), --drum-center (m), --omega (rad/s) or --rpm,
    --gravity (m/s^2, along -z).

    None for an h5md source given no --drum-radius (the file's drum).  ``from_files`` (an LMGC90 run,
    whose DATBOX may hold the drum): a DrumGiven of the flags given, each checked, none required.
    """
    import numpy as np

    from .io import DrumGiven
    from .io.importers.formats import find_format
    from .types import Drum

    key = str(fmt).lower()
    form = find_format(key)
    if omega is not None and rpm is not None:
        raise DrumflowError("give the drum speed once: --omega W (rad/s) or --rpm X, not both")
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise DrumflowError(f"--drum-radius {radius!r} is out of range: allowed (0, inf) m")
    if center is not None and not np.isfinite(center).all():
        raise DrumflowError(f"--drum-center {' '.join(map(str, center))} must be two finite numbers (m)")
    if gravity is not None and not (np.isfinite(gravity) and gravity > 0):
        raise DrumflowError(f"--gravity {gravity!r} is out of range: allowed (0, inf) m/s^2")
    w = None if omega is None and rpm is None else (float(omega) if omega is not None else rpm_to_rad_s(rpm))
    if w is not None and not np.isfinite(w):
        raise DrumflowError(f"--{'omega' if omega is not None else 'rpm'} must be a finite number")
    if from_files:
        return DrumGiven(radius=radius, center=None if center is None else (float(center[0]), float(center[1])),
                         omega=w, gravity=gravity)
    if radius is None:
        if form is None or not form.drum_in_file:  # an H5MD file may carry its drum
            raise DrumflowError(f"--format {key} needs the drum: --drum-radius R (m), with --omega W (rad/s) or "
                                "--rpm X (+ counter-clockwise), and --drum-center X Z, --gravity G if not 0 0 and 9.81")
        if w is not None:
            raise DrumflowError("--omega/--rpm need --drum-radius (the drum replaces the file's /parameters/drum)")
        return None
    if w is None:
        raise DrumflowError("the drum speed is missing: pass --omega W (rad/s) or --rpm X "
                            "(+ counter-clockwise in the drum plane; 0 for a drum at rest)")
    center = (0.0, 0.0) if center is None else center
    return Drum(radius=float(radius), center=(float(center[0]), float(center[1])), omega=w,
                gravity=(0.0, -float(9.81 if gravity is None else gravity)))


def _import(args) -> int:
    from .io import import_trajectory
    from .io._options import OptionError
    from .io.importers.formats import find_format

    from_files = find_format(args.format).drum_from_files({"bodies": args.bodies})  # the run's own drum
    geometry = None
    if args.geometry is not None:
        geometry, drum = _import_geometry(args)
    else:
        drum = _import_drum(args.format, radius=args.drum_radius, center=args.drum_center, omega=args.omega,
                            rpm=args.rpm, gravity=args.gravity, from_files=from_files)
    options = _import_options(args.format, timestep=args.timestep, units=args.units, first_step=args.first_step,
                              from_time=args.from_time, plane=args.plane, columns=args.columns, group=args.group,
                              diameter=args.diameter, bodies=args.bodies, stress_compute=args.stress_compute,
                              bead_density=args.bead_density)
    try:
        run = import_trajectory(args.source, args.out, args.format, drum, force=args.force, **options)
    except OptionError as exc:  # the importers name their keywords, the command line its flags
        raise DrumflowError(exc.naming(_flag)) from None
    if geometry is not None:
        from .io import read_trajectory, set_geometry

        set_geometry(args.out, geometry)
        run = read_trajectory(args.out)
    said = _import_notes(run.config_json)
    print(json.dumps({"out": str(args.out), "beads": run.n_beads, "frames": run.n_frames,
                      "steps": [int(run.steps[0]), int(run.steps[-1])],
                      "time_s": [float(run.times[0]), float(run.times[-1])],
                      "drum": {"radius_m": run.drum.radius, "center_m": list(run.drum.center),
                               "omega_rad_s": run.drum.omega, "gravity_m_s2": list(run.drum.gravity)},
                      **said}, indent=1))
    for kind in ("notes", "warnings"):
        for line in said.get(kind, []):
            print(f"{kind[:-1]}: {line}", file=sys.stderr)
    print(f"wrote {args.out}: {run.n_frames} frames of {run.n_beads} beads", file=sys.stderr)
    return 0


def _import_geometry(args):
    """(geometry, stand-in drum) of ``import --geometry FILE``: the walls of the file, and the circle
    around their box at rest, which the importers check the beads against (docs/formats.md, section 3)."""
    given = [flag for flag, v in (("--drum-radius", args.drum_radius), ("--drum-center", args.drum_center),
                                  ("--omega", args.omega), ("--rpm", args.rpm), ("--gravity", args.gravity))
             if v is not None]
    if given:
        raise DrumflowError(f"--geometry replaces the drum options: drop {', '.join(given)} (gravity: the file's)")
    import math

    from .io import read_geometry_file
    from .types import Drum

    geometry = read_geometry_file(args.geometry)
    if geometry.kind == "drum":
        raise DrumflowError(f"{args.geometry}: kind = 'drum': give the drum options instead of --geometry")
    x0, z0, x1, z1 = geometry.box
    half = 0.5 * math.hypot(x1 - x0, z1 - z0)
    # the beads may sit on the box's edge: 2 % of room, as the importers' own check allows the drum
    drum = Drum(radius=1.02 * half, center=(0.5 * (x0 + x1), 0.5 * (z0 + z1)), omega=0.0, gravity=geometry.gravity)
    return geometry, drum


def _import_notes(config_json: str) -> dict:
    """The notes and warnings an import recorded in the trajectory's configuration (what it left out or
    flattened), as {"notes": [...], "warnings": [...]} with the empty ones left out."""
    try:
        cfg = json.loads(config_json or "{}")
    except ValueError:
        return {}
    return {k: list(cfg[k]) for k in ("notes", "warnings") if isinstance(cfg, dict) and cfg.get(k)}


def _print_config(args) -> int:
    import tomllib

    from .presets import render

    cfg = _config(args)
    name = args.preset
    if name is None and args.config is not None:
        name = tomllib.loads(args.config.read_text()).get("preset")
    sys.stdout.write(render(cfg, name or "paper"))
    return 0


def _export_vtk(args) -> int:
    from .io import export_vtk

    written = export_vtk(args.source, args.out, force=args.force)
    print(f"wrote {len(written)} files into {args.out}", file=sys.stderr)
    return 0


# verb -> what runs it (each a thin layer over the Python API)
VERBS = {"simulate": _simulate, "analyze": _analyze, "closure": _analyze, "report": _report, "sweep": _sweep,
         "reproduce": _sweep, "import": _import, "config": _print_config, "export-vtk": _export_vtk,
         "slurm-sweep": _slurm_sweep}


def _dispatch(args) -> int:
    run = VERBS.get(args.verb)
    if run is None:  # argparse already refuses this
        raise DrumflowError(f"unknown verb {args.verb!r}")
    return run(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
