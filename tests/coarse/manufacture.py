"""Manufactured trajectories for the coarse-graining tests (lab frame, SI)."""

from __future__ import annotations

import numpy as np

from drumflow.types import Drum, Frame, Run


def lattice(radius, spacing, *, center=(0.0, 0.0), level=0.0, slope=0.0, margin=None,
            jitter=0.0, rng=None, offset=(0.0, 0.0)):
    """Triangular lattice of the given spacing inside the drum, below the line
    z - cz = level + slope (x - cx); optional Gaussian jitter (std, m)."""
    margin = 0.5 * spacing if margin is None else margin
    n = int(2 * radius / spacing) + 4
    j, i = np.mgrid[-n:n + 1, -n:n + 1]
    x = spacing * (i + 0.5 * (j % 2)) + offset[0]
    z = spacing * np.sqrt(3) / 2 * j + offset[1]
    x, z = x.ravel(), z.ravel()
    keep = (np.hypot(x, z) < radius - margin) & (z <= level + slope * x)
    x, z = x[keep], z[keep]
    if jitter:
        x = x + rng.normal(0, jitter, x.size)
        z = z + rng.normal(0, jitter, z.size)
    return np.column_stack((x + center[0], z + center[1]))


def uniform_pile(radius, n, rng, *, center=(0.0, 0.0), level=0.0, margin=0.0):
    """n points uniform in the part of the drum below z - cz = level."""
    out = np.empty((0, 2))
    while out.shape[0] < n:
        p = rng.uniform(-radius, radius, (4 * n, 2))
        ok = (np.hypot(p[:, 0], p[:, 1]) < radius - margin) & (p[:, 1] <= level)
        out = np.vstack((out, p[ok]))
    return out[:n] + np.asarray(center)


class StreamRun:
    """Run-like whose frames are made on demand by make(k) -> (position, velocity)."""

    def __init__(self, drum, diameter, n_frames, make, path=None):
        self.drum = drum
        self.diameter = np.asarray(diameter, dtype=float)
        self.n_frames = n_frames
        self._make = make
        if path is not None:
            self.path = path

    def frames(self):
        for k in range(self.n_frames):
            pos, vel = self._make(k)
            yield Frame(step=k, time=0.01 * k, position=pos, velocity=vel)


def run_of(drum, diameter, frames):
    """A drumflow.types.Run from a list of (position, velocity)."""
    return Run(drum=drum, diameter=np.asarray(diameter, dtype=float),
               frame_list=tuple(Frame(step=k, time=0.01 * k, position=p, velocity=v)
                                for k, (p, v) in enumerate(frames)))


def rotation(pos, center, w):
    """Velocity of a counter-clockwise solid rotation w about center: w (-z, x)."""
    r = pos - np.asarray(center)
    return w * np.column_stack((-r[:, 1], r[:, 0]))


__all__ = ["Drum", "lattice", "uniform_pile", "StreamRun", "run_of", "rotation"]
