"""Sweeps on a real dask cluster: a scheduler and two workers started as separate processes.

Also ``drumflow slurm-sweep`` (drumflow.sweep.slurm, dask-jobqueue) without SLURM: its job
script, run here with bash instead of sbatch (the worker it starts joins the scheduler with
the threads and environment asked for), and the sweep it runs, on the cluster above.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from drumflow.cli import main
from drumflow.io import read_trajectory
from drumflow.sweep.slurm import SlurmJobs, slurm_cluster, sweep_argv
from drumflow.types import DrumflowError
from tests.reliability._util import TINY_SWEEP

BIN = Path(sys.executable).parent

TINY = TINY_SWEEP  # seconds per member, big enough for the closure to fit


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 20
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, request):
    """``dask scheduler`` and two ``dask worker --nthreads 1`` processes on 127.0.0.1; stopped at the end."""
    from dask.distributed import Client

    d = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    procs = []
    request.addfinalizer(lambda: _stop(procs))
    logs = []

    def start(args, name):
        log = open(d / f"{name}.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT, env=env,
                                      cwd=d, start_new_session=True))

    start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"], "scheduler")
    for k in range(2):
        start(["worker", address, "--nthreads", "1", "--nworkers", "1", "--name", f"w{k}", "--dashboard-address", ":0",
               "--local-directory", str(d / f"w{k}")], f"worker{k}")
    request.addfinalizer(lambda: [log.close() for log in logs])
    try:
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            assert sorted(client.nthreads().values()) == [1, 1]
    except Exception as exc:
        tails = {p.name: p.read_text()[-800:] for p in sorted(d.glob("*.log"))}
        raise AssertionError(f"dask cluster did not start ({exc}): {tails}") from None
    return address


def _tiny(tmp_path) -> Path:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    return cfg


def test_sweep_on_a_scheduler_equals_the_serial_sweep(tmp_path, cluster):
    cfg = _tiny(tmp_path)
    argv = ["sweep", "--preset", "quick", "--config", str(cfg), "--rpm", "30", "--runs", "2"]
    assert main([*argv, "--out", str(tmp_path / "serial")]) == 0  # first, so the workers find numba's cache
    assert main([*argv, "--out", str(tmp_path / "dask"), "--scheduler", cluster]) == 0

    from dask.distributed import Client

    with Client(cluster, timeout=30) as client:  # the members ran on the two workers
        prefixes = client.run_on_scheduler(lambda dask_scheduler: sorted(dask_scheduler.task_prefixes))
    assert {"run_member", "surface_pass", "field_pass"} <= set(prefixes)  # simulation and both coarse passes

    for k in range(2):
        a = read_trajectory(tmp_path / "serial" / "rpm30" / f"run{k:02d}.h5")
        b = read_trajectory(tmp_path / "dask" / "rpm30" / f"run{k:02d}.h5")
        assert a.n_frames == b.n_frames == 15
        for fa, fb in zip(a.frames(), b.frames()):
            np.testing.assert_array_equal(fa.position, fb.position)
            np.testing.assert_array_equal(fa.velocity, fb.velocity)
    with xr.open_dataset(tmp_path / "serial" / "fields_rpm30.nc", engine="h5netcdf") as s, \
            xr.open_dataset(tmp_path / "dask" / "fields_rpm30.nc", engine="h5netcdf") as c:
        assert set(s.data_vars) == set(c.data_vars) and len(s.data_vars) > 10
        for name in s.data_vars:
            np.testing.assert_array_equal(s[name].values, c[name].values, err_msg=name)
        for name in ("theta_deg", "K", "nu_star", "R2_F", "R2_G", "n_frames", "n_runs"):
            assert s.attrs[name] == c.attrs[name], name
        assert int(s.attrs["n_runs"]) == 2


# --------------------------------------------------------------------------- SLURM (dask-jobqueue)


SLURM_ARGS = ["--queue", "compute", "--account", "proj42", "--cpus", "2", "--memory", "4GB",
              "--walltime", "24:00:00", "--prologue", "echo drumflow-job-starts", "--sbatch=--qos=long",
              "--host", "127.0.0.1"]
JOBS = SlurmJobs(queue="compute", account="proj42", cpus=2, memory="4GB", walltime="24:00:00",
                 prologue=("echo drumflow-job-starts",), sbatch=("--qos=long",), host="127.0.0.1", jobs=1)


def test_slurm_job_script(tmp_path, capsys):
    pytest.importorskip("dask_jobqueue")
    assert main(["slurm-sweep", "--print-job-script", *SLURM_ARGS, "--out", str(tmp_path / "paper")]) == 0
    script = capsys.readouterr().out
    lines = [ln for ln in script.splitlines() if ln.strip()]
    assert lines[0] == "#!/usr/bin/env bash"
    for want in ("#SBATCH -J drumflow", "#SBATCH -p compute", "#SBATCH -A proj42", "#SBATCH -n 1",
                 "#SBATCH --cpus-per-task=2", "#SBATCH --mem=4G", "#SBATCH -t 24:00:00", "#SBATCH --qos=long",
                 f"#SBATCH -o {tmp_path / 'paper' / 'slurm-logs'}/drumflow-%J.out",
                 "export NUMBA_NUM_THREADS=2 OMP_NUM_THREADS=1", "echo drumflow-job-starts"):
        assert want in lines, (want, script)
    worker = lines[-1].split()
    assert worker[:3] == [sys.executable, "-m", "distributed.cli.dask_worker"]
    assert worker[3].startswith("tcp://127.0.0.1:")
    assert worker[worker.index("--nthreads") + 1] == "1"
    assert lines.index("export NUMBA_NUM_THREADS=2 OMP_NUM_THREADS=1") < len(lines) - 1
    assert main(["slurm-sweep", "--print-job-script", "--cpus", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["drumflow slurm-sweep: error: --cpus 0 is out of range: allowed [1, inf)"]
    assert main(["slurm-sweep", "--rpm", "6"]) == 2
    assert "--out DIR is required" in capsys.readouterr().err


def test_slurm_sweep_argv():
    """The sweep run on the jobs: the options given, and only those (the verb's defaults for the rest)."""
    assert sweep_argv("reproduce", Path("/scratch/p"), rpm=[2.0, 6.0], runs=20) == [
        "reproduce", "--out", "/scratch/p", "--rpm", "2.0", "6.0", "--runs", "20"]
    argv = sweep_argv("sweep", Path("/s"), preset="paper", config=Path("my.toml"), force=True,
                      sets=[["materials.friction_bead=0.2,0.4"],
                            ["beads.d_min=0.003,0.006", "beads.d_max=0.0036,0.0072"]])
    assert argv == ["sweep", "--out", "/s", "--preset", "paper", "--config", "my.toml", "--set",
                    "materials.friction_bead=0.2,0.4", "--set", "beads.d_min=0.003,0.006", "beads.d_max=0.0036,0.0072",
                    "--force"]
    with pytest.raises(DrumflowError, match="--jobs 0 is out of range"):
        SlurmJobs(jobs=0)


def test_slurm_sweep_runs_the_sweep_on_its_scheduler(tmp_path, cluster, monkeypatch, capsys):
    """drumflow slurm-sweep end to end, the running dask cluster standing in for the SLURM jobs."""
    from drumflow.sweep import slurm

    asked = []

    @contextlib.contextmanager
    def scheduler(jobs, out):
        asked.append((jobs, out))
        yield cluster

    monkeypatch.setattr(slurm, "slurm_scheduler", scheduler)
    out = tmp_path / "slurm"
    assert main(["slurm-sweep", "--verb", "sweep", "--config", str(_tiny(tmp_path)), "--rpm", "30", "--runs", "1",
                 "--out", str(out), "--jobs", "2", "--cpus", "1"]) == 0
    assert asked == [(SlurmJobs(jobs=2, cpus=1), out)]
    ran = capsys.readouterr().err
    cfg = tmp_path / "tiny.toml"
    assert f"drumflow sweep --out {out} --config {cfg} --rpm 30.0 --runs 1 --scheduler {cluster}" in ran
    with xr.open_dataset(out / "fields_rpm30.nc", engine="h5netcdf") as f:
        assert int(f.attrs["n_runs"]) == 1 and int(f.attrs["n_frames"]) == 15  # one member of the tiny config


def test_slurm_job_script_run_by_bash_starts_a_worker_of_the_cluster(tmp_path):
    """What a SLURM node would do with the script: its worker joins, one thread, the numba threads set."""
    pytest.importorskip("dask_jobqueue")
    from dask.distributed import Client

    cluster = slurm_cluster(JOBS, tmp_path / "paper")
    job = tmp_path / "job.sh"
    job.write_text(cluster.job_script())
    proc = subprocess.Popen(["bash", str(job)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, cwd=tmp_path)
    try:
        with Client(cluster.scheduler_address, timeout=30) as client:
            client.wait_for_workers(1, timeout=90)
            assert list(client.nthreads().values()) == [1]
            env = client.submit(lambda: os.environ.get("NUMBA_NUM_THREADS"), pure=False).result(timeout=30)
            assert env == "2"
    finally:
        _stop([proc])
        cluster.close()
    assert "drumflow-job-starts" in proc.stdout.read()
