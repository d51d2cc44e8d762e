"""Analysis axes: the free-surface slope and origin measured from the data.

Method (first, cheap pass over all frames): each bead's area pi d_i^2/4 is
spread uniformly over a d x d square about its centre and binned on a
gravity-aligned lab grid (columns d wide, rows d/2 high), giving a
volume-fraction estimate ``nu_est = deposited area / (frames x bin area)``
that does not alias with the layering of a packing.
After a 3 x 3 bin box average, each column over the central part of the drum
(``|X| <= central_fraction R`` about the centre) is scanned downwards; the free
surface is where ``nu_est`` first reaches half the bulk value and stays above it
for 1.5 d below (linear interpolation between bin centres).  A least-squares
line through these points gives the slope; the bulk value is first a robust
estimate, then the mean over bins 3 d below that line and 2 d inside the wall,
and the line is fitted again.  With ``theta_deg`` given only the line's offset
is fitted.

Conventions (lab frame x right, z up, gravity -z; in general "up" is -g):

- ``theta_deg`` >= 0 is the slope magnitude.  ``lab_slope_deg`` is signed,
  positive when the surface rises towards lab +x.  For Omega > 0
  (counter-clockwise) the wall drags the pile up on the right, so the slope is
  positive and downhill is towards lab -x.
- ``e_x`` points downhill along the fitted surface: from the data when the
  measured slope is at least 1 degree, otherwise (nearly flat surface, or
  theta given) towards lab -x for Omega > 0 and lab +x for Omega <= 0.
- ``e_z`` is the normal pointing out of the pile (up).  For Omega > 0 the
  frame (e_x, e_z) is the mirror image of the lab frame (``mirrored`` = 1).
- Origin: the point of the fitted surface line closest to the drum centre.
  So z < 0 inside the pile and the centre sits at (0, center_d[1]).
- Cells: square, side ``cell`` d; column centres at x = k cell (a column runs
  through x = 0), row edges at z = k cell (the surface z = 0 is a row edge);
  the grid covers the whole drum.

Other geometries (a run's ``geometry``, drumflow.geometry; docs/method.md, "Geometries beyond
the drum") take their axes from the geometry, with no surface fit: the silo the lab axes with the
origin at the outlet's centre (0, 0), the incline its simulation frame (x down the slope, z normal
to the base, origin on the base line, periodic x).  Their grid covers the geometry's box: row
edges at z = k cell (the floor or the base line z = 0 is a row edge), the columns centred on the
box (the silo: symmetric about the outlet) or, when periodic, starting at the period's x0.  Their
surface pass bins the bead area on the box in the lab frame (X = x, Z = z, m), a diagnostic only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drumflow.geometry import Geometry
from drumflow.types import Drum, DrumflowError

from ._kernels import cell_index, histogram_spread, to_analysis_frame
from ._validate import check_frame, check_run, geometry_key, run_geometry, run_label, same_drum, same_geometry

__all__ = ["AnalysisGrid", "SurfaceDensity", "surface_density", "free_surface_slope",
           "grid_from_density", "geometry_grid", "analysis_grid", "mean_diameter", "time_blocks"]

FLAT_DEG = 1.0  # below this measured slope the downhill sense comes from omega


def _gravity_frame(drum: Drum):
    g = np.asarray(drum.gravity, dtype=float)
    up = -g / np.hypot(*g)
    hor = np.array([up[1], -up[0]])
    return hor, up


def mean_diameter(runs) -> float:
    """Mean bead diameter (m) over all beads of all runs, which must share one drum and one
    geometry (reads no frames)."""
    runs = list(runs)
    if not runs:
        raise DrumflowError("no runs given")
    labels = [run_label(run, k) for k, run in enumerate(runs)]
    for run, label in zip(runs, labels):
        check_run(run, label)
    same_geometry(runs, labels)
    same_drum(runs, labels)
    return float(np.concatenate([np.asarray(run.diameter, dtype=float) for run in runs]).mean())


@dataclass
class SurfaceDensity:
    """Bead area deposited on a gravity-aligned lab grid (mergeable by sum).

    Coordinates X (horizontal) and Z (up) relative to the drum centre, m; for a silo or an
    incline (``geometry`` not None) the lab x, z (m, x wrapped into the period), over its box.
    hist : (nz, nx) sum over frames of the area pi d_i^2 / 4, each bead's spread
           over a d x d square about its centre (m^2)
    """

    drum: Drum
    d_mean_m: float
    bin_x: float
    bin_z: float
    x0: float
    z0: float
    hist: np.ndarray
    n_frames: int = 0
    n_samples: int = 0
    outside: int = 0
    blocks: list = field(default_factory=list, compare=False, repr=False)  # per time block (one run only)
    geometry: Geometry | None = field(default=None, compare=False, repr=False)  # None: the drum

    @classmethod
    def empty(cls, drum: Drum, d_mean_m: float, geometry: Geometry | None = None) -> SurfaceDensity:
        bx, bz = d_mean_m, 0.5 * d_mean_m
        if geometry is not None:
            x_min, z_min, x_max, z_max = geometry.box
            nx = int(np.ceil((x_max - x_min) / bx))
            nz = int(np.ceil((z_max - z_min) / bz))
            return cls(drum, float(d_mean_m), bx, bz, float(x_min), float(z_min), np.zeros((nz, nx)),
                       geometry=geometry)
        r = float(drum.radius)
        nx = int(np.ceil(2 * r / bx))
        nz = int(np.ceil(2 * r / bz))
        return cls(drum, float(d_mean_m), bx, bz, -0.5 * nx * bx, -0.5 * nz * bz,
                   np.zeros((nz, nx)))

    def merge(self, other: SurfaceDensity) -> SurfaceDensity:
        if (other.hist.shape != self.hist.shape or other.d_mean_m != self.d_mean_m
                or other.bin_x != self.bin_x):
            raise DrumflowError("cannot merge surface densities built with different grids "
                                "(mean diameter or drum differ)")
        if geometry_key(other.geometry) != geometry_key(self.geometry):
            raise DrumflowError("cannot merge surface densities of different geometries")
        self.hist = self.hist + other.hist
        self.blocks = []  # the time blocks of one run do not survive a merge with another
        self.n_frames += other.n_frames
        self.n_samples += other.n_samples
        self.outside += other.outside
        return self

    def volume_fraction(self) -> np.ndarray:
        """(nz, nx) estimate of nu from the area-weighted centre histogram."""
        if self.n_frames == 0:
            raise DrumflowError("surface density has no frames")
        return self.hist / (self.n_frames * self.bin_x * self.bin_z)

    def centres(self):
        nz, nx = self.hist.shape
        return (self.x0 + (np.arange(nx) + 0.5) * self.bin_x,
                self.z0 + (np.arange(nz) + 0.5) * self.bin_z)


def surface_density(run, d_mean_m: float, *, label=None, progress=False, blocks: int = 0) -> SurfaceDensity:
    """First pass over one run: the SurfaceDensity of its frames (validates every frame).

    blocks : when >= 2 and the run knows its ``n_frames``, also the density of each of that many
             consecutive blocks of frames, in ``.blocks`` (the slope per time block)
    """
    label = label or run_label(run)
    n_beads = check_run(run, label)
    drum = run.drum
    geo = run_geometry(run, label)
    dens = SurfaceDensity.empty(drum, d_mean_m, geo)
    block_of = time_blocks(getattr(run, "n_frames", None), blocks)
    if block_of is not None:
        dens.blocks = [SurfaceDensity.empty(drum, d_mean_m, geo) for _ in range(int(block_of.max()) + 1)]
    hor, up = _gravity_frame(drum)
    c = np.asarray(drum.center, dtype=float)
    w = np.pi * np.asarray(run.diameter, dtype=float) ** 2 / 4.0
    nz, nx = dens.hist.shape
    for k, frame in enumerate(_progress(run.frames(), progress, f"{label}: surface pass", run)):
        pos, _ = check_frame(frame, n_beads, label, k)
        if geo is None:
            rel = pos - c
            X = np.ascontiguousarray(rel @ hor)
            Z = np.ascontiguousarray(rel @ up)
        else:
            X = np.ascontiguousarray(pos[:, 0] if geo.periodic is None else geo.periodic.wrap(pos[:, 0]))
            Z = np.ascontiguousarray(pos[:, 1])
        dens.outside += histogram_spread(X, Z, w, d_mean_m, dens.x0, dens.z0, dens.bin_x,
                                         dens.bin_z, nx, nz, dens.hist)
        dens.n_frames += 1
        dens.n_samples += n_beads
        if block_of is not None and k < block_of.size:
            b = dens.blocks[block_of[k]]
            b.outside += histogram_spread(X, Z, w, d_mean_m, b.x0, b.z0, b.bin_x, b.bin_z, nx, nz, b.hist)
            b.n_frames += 1
            b.n_samples += n_beads
    if dens.n_frames == 0:
        raise DrumflowError(f"{label}: trajectory has no frames")
    if block_of is not None and dens.n_frames != block_of.size:
        dens.blocks = []  # the run held another number of frames than it announced: no blocks
    return dens


def time_blocks(n_frames, blocks: int):
    """Block index of each frame (int array of n_frames) for ``blocks`` consecutive, nearly equal
    blocks; None when blocks < 2 or n_frames is unknown or smaller than 2 frames per block."""
    if n_frames is None or blocks is None or int(blocks) < 2 or int(n_frames) < 2 * int(blocks):
        return None
    n, b = int(n_frames), int(blocks)
    return (np.arange(n) * b) // n


def _progress(it, enabled, desc, run=None):
    if not enabled:
        return it
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return it
    return tqdm(it, desc=desc, total=getattr(run, "n_frames", None), leave=False)


def _box3(a, mask):
    """3 x 3 box mean of a over the bins where mask is True."""
    am = np.where(mask, a, 0.0)
    mm = mask.astype(float)
    pa = np.pad(am, 1)
    pm = np.pad(mm, 1)
    s = np.zeros_like(am)
    m = np.zeros_like(am)
    nz, nx = a.shape
    for dz in range(3):
        for dx in range(3):
            s += pa[dz:dz + nz, dx:dx + nx]
            m += pm[dz:dz + nz, dx:dx + nx]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(m > 0, s / np.where(m > 0, m, 1), 0.0)


def _crossings(S, inside, xc, zc, half, xmax, bz, below):
    """Free-surface height in each column with |x| <= xmax (topmost robust half crossing)."""
    xs, zs = [], []
    nz = S.shape[0]
    for i in np.flatnonzero(np.abs(xc) <= xmax):
        col = S[:, i]
        ok = inside[:, i] & (col >= half)
        for j in range(nz - 1, below - 1, -1):
            if not ok[j] or not ok[j - below:j].all():
                continue
            above = col[j + 1] if (j + 1 < nz and inside[j + 1, i]) else 0.0
            t = 1.0 if col[j] == above else (col[j] - half) / (col[j] - above)
            zs.append(zc[j] + min(max(t, 0.0), 1.0) * bz)
            xs.append(xc[i])
            break
    return np.asarray(xs), np.asarray(zs)


def free_surface_slope(density: SurfaceDensity, *, theta_deg=None, central_fraction=0.5):
    """Fit the mean free surface Z = a + b X (gravity frame about the drum centre, m).

    Returns a dict: intercept_m a, slope b, theta_deg (magnitude), lab_slope_deg
    (signed, + rising towards +X), n_columns, rms_d, bulk_nu, half_level, method.
    """
    if density.geometry is not None:
        raise DrumflowError(f"free surface: a {density.geometry.kind} has no fitted free surface: allowed "
                            "for a drum only")
    drum = density.drum
    d = density.d_mean_m
    r = float(drum.radius)
    nu = density.volume_fraction()
    xc, zc = density.centres()
    XX, ZZ = np.meshgrid(xc, zc)
    inside = np.hypot(XX, ZZ) < r
    S = _box3(nu, inside)
    below = int(round(1.5 * d / density.bin_z))
    pos = S[inside & (S > 0)]
    if pos.size == 0:
        raise DrumflowError("free surface not found: no beads inside the drum")
    top = np.quantile(pos, 0.9)
    bulk = float(S[inside & (S >= 0.5 * top)].mean())
    omega = float(drum.omega)
    fixed_b = None
    if theta_deg is not None:
        fixed_b = np.tan(np.radians(theta_deg)) * (1.0 if omega > 0 else -1.0)
    a = b = None
    for _ in range(2):
        xs, zs = _crossings(S, inside, xc, zc, 0.5 * bulk, central_fraction * r,
                            density.bin_z, below)
        if xs.size < 3:
            raise DrumflowError(
                f"free surface not found: only {xs.size} columns of the central part of the "
                f"drum cross half the bulk volume fraction ({bulk:.3f})")
        if fixed_b is None:
            b, a = np.polyfit(xs, zs, 1)
        else:
            b = fixed_b
            a = float(np.mean(zs - b * xs))
        deep = inside & (ZZ < a + b * XX - 3 * d) & (np.hypot(XX, ZZ) < r - 2 * d)
        if deep.sum() >= 5:
            bulk = float(nu[deep].mean())
    resid = zs - (a + b * xs)
    lab_slope = float(np.degrees(np.arctan(b)))
    return dict(intercept_m=float(a), slope=float(b), theta_deg=abs(lab_slope),
                lab_slope_deg=lab_slope, n_columns=int(xs.size),
                rms_d=float(np.sqrt(np.mean(resid**2)) / d), bulk_nu=bulk,
                half_level=0.5 * bulk, central_fraction=float(central_fraction),
                method=("given" if theta_deg is not None else "measured"))


@dataclass(frozen=True)
class AnalysisGrid:
    """Analysis axes and square cells (units of d), with the lab transform.

    drum, d_mean_m (m), g (m/s^2); theta_deg (slope magnitude), lab_slope_deg
    (signed, + rising towards lab +x); origin_m, e_x, e_z (lab, m / unit);
    cell (d); x0, z0 lower-left grid corner (d); nx, nz; center_d (d);
    radius_d (d); theta_method; surface (fit diagnostics); geometry: the silo or incline whose
    axes these are (:func:`geometry_grid`), None for the drum (then center_d and radius_d are its
    placeholder drum's: the box centre and half its diagonal).
    """

    drum: Drum
    d_mean_m: float
    g: float
    theta_deg: float
    lab_slope_deg: float
    origin_m: tuple
    e_x: tuple
    e_z: tuple
    cell: float
    x0: float
    z0: float
    nx: int
    nz: int
    center_d: tuple
    radius_d: float
    theta_method: str
    surface: dict = field(default_factory=dict, compare=False)
    geometry: Geometry | None = field(default=None, compare=False)

    @property
    def gravity(self) -> tuple:
        """(g_x, g_z) in the lab (m/s^2): the geometry's, else the drum's."""
        src = self.drum.gravity if self.geometry is None else self.geometry.gravity
        return tuple(float(v) for v in src)

    @property
    def n_cells(self) -> int:
        return self.nx * self.nz

    @property
    def x(self) -> np.ndarray:
        """Cell-centre x (d)."""
        return self.x0 + (np.arange(self.nx) + 0.5) * self.cell

    @property
    def z(self) -> np.ndarray:
        """Cell-centre z (d)."""
        return self.z0 + (np.arange(self.nz) + 0.5) * self.cell

    @property
    def velocity_scale(self) -> float:
        """sqrt(g d) (m/s)."""
        return float(np.sqrt(self.g * self.d_mean_m))

    @property
    def mirrored(self) -> bool:
        """True when (e_x, e_z) is a reflection of the lab (x, z) frame."""
        return bool(self.e_x[0] * self.e_z[1] - self.e_x[1] * self.e_z[0] < 0)

    @property
    def key(self) -> tuple:
        dr = self.drum
        key = (self.origin_m, self.e_x, self.e_z, self.d_mean_m, self.g, self.cell, self.x0,
               self.z0, self.nx, self.nz, float(dr.radius), tuple(map(float, dr.center)),
               float(dr.omega))
        return key if self.geometry is None else (*key, geometry_key(self.geometry))

    def transform(self, position, velocity):
        """Lab (N, 2) position (m), velocity (m/s) -> x, z (d), drum-frame vx, vz (sqrt(g d)).

        A silo or an incline has no moving frame (lab velocity); a periodic x is first wrapped
        into its period."""
        n = position.shape[0]
        x, z, vx, vz = (np.empty(n) for _ in range(4))
        dr = self.drum
        cx, cz, omega = float(dr.center[0]), float(dr.center[1]), float(dr.omega)
        geo = self.geometry
        if geo is not None:
            cx = cz = omega = 0.0
            if geo.periodic is not None:
                position = np.column_stack((geo.periodic.wrap(position[:, 0]), position[:, 1]))
        to_analysis_frame(position, velocity, cx, cz, omega, self.origin_m[0], self.origin_m[1], self.e_x[0],
                          self.e_x[1], self.e_z[0], self.e_z[1], 1.0 / self.d_mean_m,
                          1.0 / self.velocity_scale, x, z, vx, vz)
        return x, z, vx, vz

    def cells(self, x, z):
        """Flat cell index (iz * nx + ix, -1 off-grid) of points (d); returns (index, n_outside)."""
        out = np.empty(x.shape[0], dtype=np.int64)
        n_out = cell_index(x, z, self.x0, self.z0, self.cell, self.nx, self.nz, out)
        return out, int(n_out)


def grid_from_density(density: SurfaceDensity, *, theta_deg=None, cell=1.0,
                      central_fraction=0.5) -> AnalysisGrid:
    """Analysis axes and cells from a (merged) SurfaceDensity; see the module docstring.

    A density of a silo or an incline gives :func:`geometry_grid` (theta_deg must then be None)."""
    if not (np.isfinite(cell) and cell > 0):
        raise DrumflowError(f"cell size {cell!r} must be a positive number (units of d)")
    if density.geometry is not None:
        if theta_deg is not None:
            raise DrumflowError(f"theta_deg = {theta_deg!r} applies to a drum only: allowed None for a "
                                f"{density.geometry.kind} (its axes come from the geometry)")
        return geometry_grid(density.geometry, density.drum, density.d_mean_m, cell=cell)
    if theta_deg is not None and not (np.isfinite(theta_deg) and 0 <= theta_deg < 90):
        raise DrumflowError(f"theta_deg {theta_deg!r} must be in [0, 90) degrees")
    drum = density.drum
    d = density.d_mean_m
    fit = free_surface_slope(density, theta_deg=theta_deg, central_fraction=central_fraction)
    a, b = fit["intercept_m"], fit["slope"]
    omega = float(drum.omega)
    if theta_deg is None and fit["theta_deg"] >= FLAT_DEG:
        sense = -np.sign(b)
    else:
        sense = -1.0 if omega > 0 else 1.0
    norm = np.hypot(1.0, b)
    ex_g = sense * np.array([1.0, b]) / norm
    ez_g = np.array([-b, 1.0]) / norm
    foot_g = np.array([-b * a, a]) / (1.0 + b * b)
    hor, up = _gravity_frame(drum)
    e_x = ex_g[0] * hor + ex_g[1] * up
    e_z = ez_g[0] * hor + ez_g[1] * up
    c = np.asarray(drum.center, dtype=float)
    origin = c + foot_g[0] * hor + foot_g[1] * up
    center_d = ((c - origin) @ e_x / d, (c - origin) @ e_z / d)
    r_d = float(drum.radius) / d
    kx0 = int(np.floor((center_d[0] - r_d) / cell + 0.5))
    kx1 = int(np.ceil((center_d[0] + r_d) / cell - 0.5))
    kz0 = int(np.floor((center_d[1] - r_d) / cell))
    kz1 = int(np.ceil((center_d[1] + r_d) / cell))
    method = ("given" if theta_deg is not None else
              "measured: line fit of the half-bulk iso-line of the area-weighted centre "
              f"density over |X| <= {central_fraction:g} R")
    return AnalysisGrid(
        drum=drum, d_mean_m=float(d), g=float(np.hypot(*np.asarray(drum.gravity, dtype=float))),
        theta_deg=float(theta_deg) if theta_deg is not None else fit["theta_deg"],
        lab_slope_deg=fit["lab_slope_deg"], origin_m=(float(origin[0]), float(origin[1])),
        e_x=(float(e_x[0]), float(e_x[1])), e_z=(float(e_z[0]), float(e_z[1])),
        cell=float(cell), x0=(kx0 - 0.5) * cell, z0=kz0 * cell, nx=kx1 - kx0 + 1,
        nz=kz1 - kz0, center_d=(float(center_d[0]), float(center_d[1])), radius_d=r_d,
        theta_method=method, surface=fit)


GEOMETRY_AXES = {
    "silo": "silo: lab axes (e_x = +x, e_z = +z), origin at the outlet's centre, no surface fit",
    "incline": "incline: the slope frame of the simulation (e_x down the slope, e_z normal to the base), "
               "origin on the base line (z = 0), periodic x, no surface fit",
}


def geometry_grid(geometry: Geometry, drum: Drum, d_mean_m: float, *, cell=1.0) -> AnalysisGrid:
    """The AnalysisGrid of a silo or an incline: the geometry's axes, cells of ``cell`` d over its box.

    drum : the run's placeholder drum (kept for the grid's identity; nothing geometric is read from it)
    theta_deg is the tilt of gravity from -e_z (the incline's angle; 0 for the silo), lab_slope_deg
    its negative (the base falls towards +x); center_d and radius_d are the box's centre and half its
    diagonal (d).
    """
    if not (np.isfinite(cell) and cell > 0):
        raise DrumflowError(f"cell size {cell!r} must be a positive number (units of d)")
    if geometry.kind not in GEOMETRY_AXES:
        raise DrumflowError(f"geometry kind = {geometry.kind!r} has no analysis frame here: allowed "
                            f"{list(GEOMETRY_AXES)}")
    d = float(d_mean_m)
    x_min, z_min, x_max, z_max = (float(v) / d for v in geometry.box)
    nx = max(1, int(np.ceil((x_max - x_min) / cell - 1e-9)))
    if geometry.periodic is not None:
        x0 = float(geometry.periodic.x0) / d
    else:
        x0 = 0.5 * (x_min + x_max) - 0.5 * nx * cell
    kz0 = int(np.floor(z_min / cell + 1e-9))
    kz1 = max(kz0 + 1, int(np.ceil(z_max / cell - 1e-9)))
    gx, gz = geometry.gravity
    theta = float(np.degrees(np.arctan2(gx, -gz)))
    return AnalysisGrid(
        drum=drum, d_mean_m=d, g=geometry.g, theta_deg=theta, lab_slope_deg=0.0 - theta, origin_m=(0.0, 0.0),
        e_x=(1.0, 0.0), e_z=(0.0, 1.0), cell=float(cell), x0=float(x0), z0=kz0 * float(cell), nx=nx,
        nz=kz1 - kz0, center_d=(0.5 * (x_min + x_max), 0.5 * (z_min + z_max)),
        radius_d=0.5 * float(np.hypot(x_max - x_min, z_max - z_min)), theta_method=GEOMETRY_AXES[geometry.kind],
        surface={}, geometry=geometry)


def analysis_grid(runs, *, theta_deg=None, cell=1.0, progress=False,
                  central_fraction=0.5) -> AnalysisGrid:
    """Measure the free surface over all frames of all runs and build the AnalysisGrid."""
    runs = list(runs)
    d = mean_diameter(runs)  # checks the runs and that they share one drum
    labels = [run_label(r, k) for k, r in enumerate(runs)]
    dens = None
    for r, lab in zip(runs, labels):
        dk = surface_density(r, d, label=lab, progress=progress)
        dens = dk if dens is None else dens.merge(dk)
    return grid_from_density(dens, theta_deg=theta_deg, cell=cell,
                             central_fraction=central_fraction)
