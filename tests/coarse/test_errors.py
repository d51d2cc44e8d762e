"""Bad input: a one-line DrumflowError that names the fault (and the file, if any)."""

import numpy as np
import pytest

from drumflow.coarse import coarse_grain
from drumflow.types import Drum, DrumflowError

from .manufacture import StreamRun, lattice, run_of


def _frames(n_frames=3, d=2e-3):
    pos = lattice(15 * d, 1.1 * d)
    return [(pos.copy(), np.zeros_like(pos)) for _ in range(n_frames)], d


def _raises(runs, *patterns, **kw):
    with pytest.raises(DrumflowError) as info:
        coarse_grain(runs, **kw)
    msg = str(info.value)
    assert "\n" not in msg
    for p in patterns:
        assert p in msg, msg
    return msg


def test_nan_position_names_file_frame_and_bead():
    frames, d = _frames()
    frames[2][0][17, 1] = np.nan
    run = StreamRun(Drum(radius=15 * d), np.full(len(frames[0][0]), d), 3,
                    lambda k: frames[k], path="runs/member_07.h5")
    _raises([run], "runs/member_07.h5", "frame 2", "position", "NaN", "bead 17")


def test_infinite_velocity_is_refused():
    frames, d = _frames()
    frames[1][1][4, 0] = np.inf
    run = run_of(Drum(radius=15 * d), np.full(len(frames[0][0]), d), frames)
    _raises([run], "frame 1", "velocity", "bead 4")


def test_mismatched_shapes_are_named():
    frames, d = _frames()
    n = len(frames[0][0])
    short = run_of(Drum(radius=15 * d), np.full(n - 1, d), frames)
    _raises([short], "position", f"({n}, 2)", f"({n - 1}, 2)")
    frames3 = [(p, np.zeros((n, 3))) for p, _ in frames]
    _raises([run_of(Drum(radius=15 * d), np.full(n, d), frames3)], "velocity", f"({n}, 3)")
    bad_d = run_of(Drum(radius=15 * d), np.full((n, 1), d), frames)
    _raises([bad_d], "diameter", "shape")


def test_empty_trajectory():
    _, d = _frames()
    run = StreamRun(Drum(radius=15 * d), np.full(10, d), 0, None, path="empty.h5")
    _raises([run], "empty.h5", "no frames")


def test_runs_with_different_drums():
    frames, d = _frames()
    n = len(frames[0][0])
    a = run_of(Drum(radius=15 * d, omega=0.5), np.full(n, d), frames)
    b = run_of(Drum(radius=15 * d, omega=0.6), np.full(n, d), frames)
    _raises([a, b], "run 1", "omega", "run 0")


def test_bad_values():
    frames, d = _frames()
    n = len(frames[0][0])
    run = run_of(Drum(radius=15 * d), np.full(n, d), frames)
    _raises([run], "temperature", temperature="kinetic")
    _raises([run], "cell", cell=0.0)
    _raises([run], "theta_deg", theta_deg=95.0)
    _raises([], "no runs")
    neg = run_of(Drum(radius=15 * d), np.r_[np.full(n - 1, d), -d], frames)
    _raises([neg], "diameter of bead", str(n - 1))
    _raises([run_of(Drum(radius=-1.0), np.full(n, d), frames)], "radius")
    _raises([run], "snapshot_frame", snapshot_frame=7)


def test_no_free_surface():
    """An empty drum region (all beads far outside the central part) has no surface."""
    d = 2e-3
    pos = np.array([[0.025, 0.0], [0.026, 0.001]])
    run = run_of(Drum(radius=15 * d), np.full(2, d), [(pos, np.zeros_like(pos))])
    _raises([run], "free surface not found")
