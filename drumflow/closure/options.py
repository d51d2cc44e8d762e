"""ClosureOptions: every choice the closure makes, validated in one place (docs/method.md).

``drumflow analyze`` uses the defaults; ``drumflow closure FIELDS.nc`` takes each of them as a
command-line option, so a fields file can be analysed again without its trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from drumflow.types import DrumflowError

from .eos import EOSExclusion

__all__ = ["ClosureOptions", "REPRESENTATIONS", "EOS_WEIGHTS", "EOS_CELLS"]

REPRESENTATIONS = ("spline", "forms", "logspline")
EOS_WEIGHTS = ("count", "equal")
EOS_CELLS = ("pile", "flowing")


def _bad(name, value, allowed):
    return DrumflowError(f"closure option {name} = {value!r} is out of range: allowed {allowed}")


@dataclass(frozen=True)
class ClosureOptions:
    """Options of :func:`drumflow.closure.closure` (defaults = docs/method.md).

    Attributes
    ----------
    eos_surface_d : float
        EOS cells at least this far below the free surface (d).
    eos_wall_d : float
        EOS cells at least this far from the wall (d).
    eos_min_count : int
        EOS cells with at least this many samples (samples).
    eos_min_cells : int
        Fewest cells the EOS fit accepts (1).
    eos_weights : {"count", "equal"}
        "count" (weight = samples, default) or "equal".
    eos_cells : {"pile", "flowing"}
        "pile" (every cell that passes the bands, default) or "flowing" (the flowing phase only:
        the window where the paper's Fig. 3 has its spread, docs/results.md); K and nu* of both
        are always recorded (K_pile, K_flowing).
    n_bins : int
        Logarithmic psi bins for F and G (1).
    psi_range : tuple of float or None
        (lo, hi) of the bins (d sqrt(g d)), or None (psi_lo_quantile .. max).
    psi_lo_quantile : float
        Count-weighted quantile of the positive psi giving the lowest edge (1).
    smoothing : float or None
        Penalty of the smoothing splines of F and G in psi; None = GCV.
    min_bin_cells : int
        Bins with fewer cells stay in F and G but not in the smooth fits (1).
    threshold : float or None
        Phase threshold (sqrt(g d)): flowing where v_x > threshold; None keeps the fields' own
        phase.
    solve_2d : bool
        Run the 2D consistency check.
    representations : tuple of str
        The smooth F, G the 2D check is solved with ("spline", "forms", "logspline"); the first is
        also reported under the file's headline names (newton_converged, psi_pred, ...).
    tol : float
        2D convergence: relative residual <= tol (1).
    max_iter : int
        2D solver steps at most (1).
    """

    eos_surface_d: float = 2.0
    eos_wall_d: float = 2.0
    eos_min_count: int = 10
    eos_min_cells: int = 10
    eos_weights: str = "count"
    eos_cells: str = "pile"
    n_bins: int = 40
    psi_range: tuple[float, float] | None = None
    psi_lo_quantile: float = 0.005
    smoothing: float | None = None
    min_bin_cells: int = 5
    threshold: float | None = None
    solve_2d: bool = True
    representations: tuple[str, ...] = ("spline", "forms")
    tol: float = 1e-8
    max_iter: int = 200

    def __post_init__(self):
        def finite(name, lo, hi, lo_open=False):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v > lo if lo_open else v >= lo) and v <= hi
            if not ok:
                raise _bad(name, v, f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")

        finite("eos_surface_d", 0.0, 1e4)
        finite("eos_wall_d", 0.0, 1e4)
        finite("eos_min_count", 1, 1e12)
        finite("eos_min_cells", 3, 1e9)
        if self.eos_weights not in EOS_WEIGHTS:
            raise _bad("eos_weights", self.eos_weights, " or ".join(EOS_WEIGHTS))
        if self.eos_cells not in EOS_CELLS:
            raise _bad("eos_cells", self.eos_cells, " or ".join(EOS_CELLS))
        finite("n_bins", 5, 10000)
        if self.psi_range is not None:
            lo, hi = self.psi_range
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise _bad("psi_range", self.psi_range, "0 < lo < hi (d sqrt(g d))")
        finite("psi_lo_quantile", 0.0, 0.5)
        if self.smoothing is not None:
            finite("smoothing", 0.0, 1e30, lo_open=True)
        finite("min_bin_cells", 1, 1e9)
        if self.threshold is not None:
            finite("threshold", -1e3, 1e3)
        reps = tuple(self.representations)
        if not reps or any(r not in REPRESENTATIONS for r in reps) or len(set(reps)) != len(reps):
            raise _bad("representations", self.representations,
                       f"one or more of {', '.join(REPRESENTATIONS)}, each once")
        object.__setattr__(self, "representations", reps)
        finite("tol", 0.0, 0.1, lo_open=True)
        finite("max_iter", 1, 100000)
        for name in ("eos_min_count", "eos_min_cells", "n_bins", "min_bin_cells", "max_iter"):
            if int(getattr(self, name)) != getattr(self, name):
                raise _bad(name, getattr(self, name), "an integer")
            object.__setattr__(self, name, int(getattr(self, name)))

    @property
    def eos_exclusion(self) -> EOSExclusion:
        return EOSExclusion(surface_d=float(self.eos_surface_d), wall_d=float(self.eos_wall_d),
                            min_count=self.eos_min_count, min_cells=self.eos_min_cells)

    def to_dict(self) -> dict[str, Any]:
        """The options as plain values, name -> value (the record of ClosureResult.options).

        Returns
        -------
        dict
            Every field by name; ``psi_range`` and ``representations`` as lists.
        """
        d = asdict(self)
        d["representations"] = list(self.representations)
        if self.psi_range is not None:
            d["psi_range"] = list(self.psi_range)
        return d

    @classmethod
    def make(cls, options: ClosureOptions | Mapping | None = None, **overrides) -> ClosureOptions:
        """Options from an instance or mapping, with keyword overrides.

        ``eos_exclude`` (an EOSExclusion or mapping of its fields) and the names
        ``newton_tol``/``newton_max_iter`` of earlier versions are accepted.

        Parameters
        ----------
        options : ClosureOptions, mapping or None
            The base: an instance, a mapping of its fields, or None for the defaults.
        **overrides
            Fields to set on top of ``options``.

        Returns
        -------
        ClosureOptions
            The options, validated.

        Raises
        ------
        DrumflowError
            For an unknown option, or a value out of its range.
        """
        if isinstance(options, ClosureOptions):
            base, kw = options, dict(overrides)
        else:  # a mapping's names are checked (and translated) as the keyword overrides are
            base, kw = cls(), {**dict(options or {}), **overrides}
        ex = kw.pop("eos_exclude", None)
        if ex is not None:
            ex = ex if isinstance(ex, EOSExclusion) else EOSExclusion(**dict(ex))
            kw.update(eos_surface_d=ex.surface_d, eos_wall_d=ex.wall_d, eos_min_count=ex.min_count,
                      eos_min_cells=ex.min_cells)
        if "newton_tol" in kw:
            kw["tol"] = kw.pop("newton_tol")
        if "newton_max_iter" in kw:
            kw["max_iter"] = kw.pop("newton_max_iter")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kw) - known)
        if unknown:
            raise DrumflowError(f"closure: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        if "psi_range" in kw and kw["psi_range"] is not None:
            kw["psi_range"] = tuple(map(float, kw["psi_range"]))
        if "representations" in kw:
            r = kw["representations"]
            kw["representations"] = (r,) if isinstance(r, str) else tuple(r)
        return replace(base, **kw)
