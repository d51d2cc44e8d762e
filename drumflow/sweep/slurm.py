"""A sweep on a SLURM cluster: SLURM jobs that each run one dask worker, the sweep run on them.

``drumflow slurm-sweep`` is its command line (docs/cluster.md).  The dask scheduler runs in the
calling process, which must stay up for the whole sweep (a login node, or a small long
allocation); dask-jobqueue (``pip install 'drumflow[cluster]'``) submits the jobs.  Every member
is one simulation on one worker: a worker runs one member at a time (one dask thread) on
``cpus`` CPUs, which the member's numba threads use.  The workers write the members' files, so
the sweep directory must be on a filesystem every node sees.  Rerunning the same command
resumes: finished members are kept and unfinished ones continue from their checkpoints.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..types import DrumflowError

__all__ = ["SlurmJobs", "slurm_cluster", "job_script", "slurm_scheduler", "sweep_argv"]


@dataclass(frozen=True)
class SlurmJobs:
    """What each SLURM job asks for; every job runs one single-threaded dask worker.

    jobs      : jobs (workers) kept running
    cpus      : CPUs per job, the numba threads of its member
    memory    : memory per job, e.g. "4GB"
    walltime  : time limit per job, "HH:MM:SS"
    queue     : SLURM partition (-p), or None
    account   : SLURM account (-A), or None
    prologue  : shell lines run before the worker starts (module load, activating the environment)
    sbatch    : extra #SBATCH options, e.g. "--qos=long"
    interface : network interface the workers reach the scheduler on (e.g. "ib0"), or None
    host      : address the scheduler listens on (instead of ``interface``), or None
    logs      : folder of the jobs' stdout and stderr (None: OUT/slurm-logs)
    """

    jobs: int = 20
    cpus: int = 2
    memory: str = "4GB"
    walltime: str = "24:00:00"
    queue: str | None = None
    account: str | None = None
    prologue: tuple[str, ...] = ()
    sbatch: tuple[str, ...] = ()
    interface: str | None = None
    host: str | None = None
    logs: Path | None = None

    def __post_init__(self):
        for name in ("jobs", "cpus"):
            value = getattr(self, name)
            if value < 1:
                raise DrumflowError(f"--{name} {value} is out of range: allowed [1, inf)")


def slurm_cluster(jobs: SlurmJobs, out: Path | None):
    """The dask-jobqueue SLURMCluster, its scheduler started in this process: one worker per job,
    one dask thread on ``jobs.cpus`` CPUs with NUMBA_NUM_THREADS set to them.  Nothing is submitted
    before it is scaled.  ``out``: the sweep directory, whose slurm-logs/ is the default log folder
    (dask-jobqueue creates it)."""
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise DrumflowError("dask-jobqueue is not installed: pip install 'drumflow[cluster]'") from None
    logs = jobs.logs or ((Path(out) / "slurm-logs") if out is not None else None)
    scheduler_options = {"dashboard_address": ":0"}
    if jobs.host:
        scheduler_options["host"] = jobs.host
    prologue = [f"export NUMBA_NUM_THREADS={jobs.cpus} OMP_NUM_THREADS=1", *jobs.prologue]
    return SLURMCluster(
        cores=1,  # one task (one member) at a time per worker ...
        processes=1,
        job_cpu=jobs.cpus,  # ... on this many CPUs, used by the member's numba threads
        memory=jobs.memory,
        walltime=jobs.walltime,
        queue=jobs.queue,
        account=jobs.account,
        job_name="drumflow",
        interface=jobs.interface,
        scheduler_options=scheduler_options,
        job_script_prologue=prologue,
        job_extra_directives=list(jobs.sbatch),
        log_directory=str(logs) if logs is not None else None,
    )


def job_script(jobs: SlurmJobs, out: Path | None) -> str:
    """The script each SLURM job would run (submits nothing)."""
    cluster = slurm_cluster(jobs, out)
    try:
        return cluster.job_script()
    finally:
        cluster.close()


@contextmanager
def slurm_scheduler(jobs: SlurmJobs, out: Path) -> Iterator[str]:
    """The address of a dask scheduler whose workers are ``jobs.jobs`` SLURM jobs (submitted on
    entry); the jobs are cancelled and the scheduler stopped on exit."""
    cluster = slurm_cluster(jobs, out)
    try:
        cluster.scale(jobs=jobs.jobs)
        yield cluster.scheduler_address
    finally:
        cluster.close()


def sweep_argv(verb: str, out: Path, *, preset: str | None = None, config: Path | None = None,
               rpm: Sequence[float] | None = None, runs: int | None = None,
               sets: Sequence[Sequence[str]] = (), force: bool = False) -> list[str]:
    """The ``drumflow`` arguments of the sweep run on the cluster (``verb``: sweep or reproduce),
    ``--scheduler ADDRESS`` left to add; options not given are left out (the verb's defaults)."""
    argv = [verb, "--out", str(out)]
    if preset is not None:
        argv += ["--preset", preset]
    if config is not None:
        argv += ["--config", str(config)]
    if rpm:
        argv += ["--rpm", *map(str, rpm)]
    if runs is not None:
        argv += ["--runs", str(runs)]
    for items in sets:
        argv += ["--set", *items]
    if force:
        argv.append("--force")
    return argv
