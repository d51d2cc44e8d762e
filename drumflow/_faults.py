"""Fault injection for the reliability tests: SIGKILL this process at a named point.

``DRUMFLOW_KILL_AT=<point>[:<count>]`` makes the ``count``-th call of ``hit(point)``
in this process (default the first) kill the process with SIGKILL, as an operator,
the OOM killer or a batch scheduler would: no exception, no ``finally``, no flush.
With ``DRUMFLOW_KILL_ONCE=<file>`` as well, only the first process to get there
dies (it creates the file first): a dask worker restarted by its nanny, or the rerun
of a command, then goes past the point.

Without ``DRUMFLOW_KILL_AT`` (always, outside the tests) ``hit`` is one comparison.
The points are listed in :data:`POINTS` (tests/reliability/test_kills.py kills at each).
"""

from __future__ import annotations

import os
import signal

__all__ = ["hit", "armed", "POINTS"]

POINTS = {
    "settle": "a chunk of solver steps while the pile settles (before the first checkpoint)",
    "frame": "a trajectory frame written and flushed, before its checkpoint",
    "checkpoint": "inside a checkpoint write: the new slot half written, 'current' not yet switched",
    "replace": "simulate --force: the new run's first checkpoint written, the old file not yet replaced",
    "import": "an imported frame written to the temporary file",
    "merge": "a sweep's or analyze's per-member accumulators being merged",
    "rename": "a finished file (fields, import, report, sweep.json) written and fsynced, not yet renamed",
}


def _parse(spec: str | None) -> tuple[str | None, int]:
    if not spec:
        return None, 0
    point, _, count = spec.partition(":")
    try:
        n = int(count) if count else 1
    except ValueError:
        n = 1
    return point, max(1, n)


_POINT, _COUNT = _parse(os.environ.get("DRUMFLOW_KILL_AT"))
_seen = 0


def armed(point: str) -> bool:
    """True when this process is set to be killed at ``point``."""
    return _POINT is not None and point == _POINT


def hit(point: str) -> None:
    """SIGKILL this process at the configured call of ``point``; otherwise return at once."""
    global _seen
    if _POINT is None or point != _POINT:
        return
    _seen += 1
    if _seen != _COUNT:
        return
    flag = os.environ.get("DRUMFLOW_KILL_ONCE")
    if flag:
        try:
            os.close(os.open(flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return  # another process (or an earlier run) has already died here
    os.kill(os.getpid(), signal.SIGKILL)
