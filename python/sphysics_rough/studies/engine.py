"""The study engine: many runs of configurations, each measured by the metric registry.

A study is a **plan** (a list of :class:`Job`: a labelled configuration, where it runs, how long),
an **executor** that runs the jobs (:class:`InlineExecutor` in this process,
:class:`SubprocessExecutor` one process per job, :class:`DaskExecutor` on a Dask cluster, local or
at a scheduler address) and a **reducer** that turns the result rows into the study's table.
Every job runs through :func:`run_job`, which measures the run with sphysics_rough.instruments.metrics and
records its cost; a failure is a row (status "failed", the error and its type), never an
exception. The sweep (sweep.py, calibrate.py), the speed/accuracy trade-off (tradeoff.py) and the
stability edges (stability.py) are plans and reducers on this engine.

Each job with a folder writes ``result.json`` there (atomically); :func:`run_study` keeps the
rows already recorded that its ``done`` rule accepts, so an interrupted study continues.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Iterable

import pandas as pd

from .. import extras
from ..core import io
from ..instruments import metrics
from ..model.config import CaseConfig
from ..version import __version__, commit

NAN = float("nan")
RESULT_FILE = "result.json"
JOB_FILE = "job.json"


@dataclasses.dataclass
class Job:
    """One run of a study. ``config``: a CaseConfig as a dict (JSON- and pickle-friendly);
    ``error``: the plan found the configuration invalid (the job is recorded failed, not run);
    ``columns``: the plan's labels, copied into the result row."""

    label: str
    config: dict
    run_dir: str | None = None         # outputs and result.json; None: no files (in memory)
    threads: int = 1
    ranks: int = 1                     # MPI ranks of the run (mpirun; docs/parallel.md), threads each
    until: float | None = None         # default: the case's time.end_time
    output_every: float | None = None  # default: the case's time.output_every
    average_fraction: float = 0.5      # metrics average over the last (1 - fraction) of the run
    max_steps: int | None = None       # runs without a folder: stop after this many steps
    chunks: int = 0                    # runs without a folder: diagnostics at this many times
    error: str = ""
    columns: dict = dataclasses.field(default_factory=dict)
    hash: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "Job":
        return cls(**data)


def empty_row(job: Job, error: str = "", error_type: str = "") -> dict:
    """A result row with every column of the engine: the job's labels, status, cost, metrics."""
    row = {**job.columns, "label": job.label, "hash": job.hash, "status": "failed", "error": error,
           "error_type": error_type, "failure": "input" if error_type == "ConfigError" else ("" if not error else "error"),
           "wall_s": NAN, "cpu_s": NAN, "particles": 0, "fluid": 0, "steps": 0,
           "simulated_s": 0.0, "until": job.until, "particle_steps_per_s": NAN, "peak_rss_mb": NAN}
    row.update(dict.fromkeys(metrics.metric_columns(), NAN))
    row["metric_errors"] = ""
    row.update(code_version())
    return row


def code_version() -> dict:
    """The code that makes a result row: the package version and the git commit of its source
    ("" from an installed wheel), recorded in every row."""
    return {"version": __version__, "commit": commit()}


def _code_label(row: dict) -> str:
    if "version" not in row:
        return "code from before versions were recorded"
    return f"sphysics_rough {row['version']}" + (f" at {row['commit']}" if row.get("commit") else "")


def same_code(row: dict) -> bool:
    """Whether a recorded row was made by this code (the same version and commit)."""
    here = code_version()
    return row.get("version") == here["version"] and (row.get("commit") or "") == here["commit"]


def code_change_note(rows: Iterable[dict]) -> str:
    """One line on the recorded rows that other code made ("" where none): how many, by which
    version and commit, against this code's."""
    other: dict[str, int] = {}
    for row in rows:
        if not same_code(row):
            other[_code_label(row)] = other.get(_code_label(row), 0) + 1
    if not other:
        return ""
    made = "; ".join(f"{n} by {label}" for label, n in other.items())
    return (f"{sum(other.values())} recorded run(s) were made by other code ({made}), not by this code "
            f"({_code_label(code_version())}): their rows are kept as they are")


def read_result(run_dir: str | Path | None) -> dict | None:
    """The result row recorded in a run folder (None: none, or unreadable: run it again)."""
    if run_dir is None:
        return None
    p = Path(run_dir) / RESULT_FILE
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def write_result(run_dir: str | Path, row: dict) -> None:
    io.write_json(Path(run_dir) / RESULT_FILE, {k: v for k, v in row.items() if k != "diagnostics"}, indent=1)


def refresh_metrics(job: "Job", row: dict) -> dict:
    """A finished job's row with the registry's metrics computed again from its folder (for a
    metric added after the run), written back to result.json; other rows are returned unchanged."""
    if row.get("status") != "ok" or job.run_dir is None:
        return row
    run_dir = Path(job.run_dir)
    row = {**row, **_job_metrics(job, CaseConfig.from_dict(job.config), run_dir, io.read_diagnostics(run_dir))}
    write_result(run_dir, row)
    return row


def _job_metrics(job: "Job", cfg: CaseConfig, run_dir: Path, diag: pd.DataFrame) -> dict:
    """The registry's metrics of a job's finished run, over the last (1 - average_fraction) of it."""
    t_end = float(diag.time.iloc[-1])
    return metrics.compute_metrics(metrics.RunContext(cfg, run_dir, diag, average_from=job.average_fraction * t_end))


# -- one job ---------------------------------------------------------------------------------------
_CORE_LOCK = threading.Lock()   # the Fortran core is one per process: one run at a time in it


def run_job(job: Job | dict) -> dict:
    """Runs one job in this process and returns its result row (written to result.json when the
    job has a folder). With a folder the run writes its outputs there and the registry's metrics
    are computed from them; without one it advances in ``chunks`` steps (at most ``max_steps``
    steps) and the row carries the diagnostics table (``row["diagnostics"]``)."""
    from ..core._binding import set_num_threads
    from ..core.simulation import Simulation, resume

    job = Job.from_dict(job) if isinstance(job, dict) else job
    if job.ranks > 1 and not job.error:
        from ..core.ranks import launched_ranks
        if launched_ranks() <= 1:
            return _run_on_ranks(job)
        return _run_job_as_rank(job)
    if job.error:
        row = empty_row(job, job.error, "ConfigError")
        if job.run_dir is not None:
            Path(job.run_dir).mkdir(parents=True, exist_ok=True)
            write_result(job.run_dir, row)
        return row
    row = empty_row(job)
    with _CORE_LOCK:
        run_dir = Path(job.run_dir) if job.run_dir is not None else None
        ckpt = _resumable_checkpoint(run_dir, job) if run_dir is not None else None
        if run_dir is not None and ckpt is None:
            for stale in ("snapshots", "diagnostics.h5", RESULT_FILE):   # a killed earlier attempt
                p = run_dir / stale
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
            run_dir.mkdir(parents=True, exist_ok=True)
        set_num_threads(int(job.threads))
        sim = None
        t0, cpu0 = time.perf_counter(), time.process_time()
        step0 = 0
        try:
            cfg = CaseConfig.from_dict(job.config)
            until = job.until if job.until is not None else cfg.time.end_time
            if ckpt is not None:   # a killed earlier attempt of this job left a checkpoint: go on from it
                sim, schedule = resume(run_dir, threads=int(job.threads), ckpt=ckpt)
                step0 = sim.step
                row["resumed_from_s"] = sim.time
                output_every = job.output_every if job.output_every is not None else schedule.output_every
                diag = sim.run(until=until, output_every=output_every, output_dir=run_dir, progress=False)
            elif run_dir is not None:
                sim = Simulation(cfg)
                diag = sim.run(until=until, output_every=job.output_every, output_dir=run_dir, progress=False)
            else:
                sim = Simulation(cfg)
                diag = _advance_in_chunks(sim, until, job)
            wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
            row.update(status="ok", wall_s=wall, cpu_s=cpu,   # (this attempt's steps over its time)
                       particle_steps_per_s=sim.n_particles * (sim.step - step0) / wall)
            if run_dir is not None:
                row.update(_job_metrics(job, cfg, run_dir, diag))
            else:
                row["diagnostics"] = diag
        except Exception as exc:   # a blow-up or a bad input is a result; a bug must still leave a row
            row.update(error=str(exc), error_type=type(exc).__name__, failure=_failure(exc),
                       wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - cpu0)
            if sim is not None and run_dir is None:
                row["diagnostics"] = sim.diagnostics()
        if sim is not None:
            row.update(particles=sim.n_particles, fluid=int(sim.initial.n_fluid), steps=sim.step, simulated_s=sim.time)
        row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if run_dir is not None:
        write_result(run_dir, row)
    return row


def _run_on_ranks(job: Job) -> dict:
    """A job of several ranks: `mpirun -n RANKS python -m sphysics_rough.studies.engine --run-job`
    in its folder (the run is split; rank 0 writes the result), then its row."""
    if job.run_dir is None:
        row = empty_row(job, f"job {job.label!r}: a run on {job.ranks} ranks needs a run folder", "ConfigError")
        return row
    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    mpirun = shutil.which("mpirun") or shutil.which("srun")
    if mpirun is None:
        row = empty_row(job, f"job {job.label!r} asks for {job.ranks} ranks, but neither mpirun nor srun is "
                             f"installed (tools/setup.sh installs OpenMPI)", "ConfigError")
        write_result(run_dir, row)
        return row
    io.write_json(run_dir / JOB_FILE, job.to_dict(), indent=1)
    env = dict(os.environ, OMP_NUM_THREADS=str(job.threads), MPLBACKEND="Agg")
    launch = [mpirun, "-n", str(job.ranks)]
    if Path(mpirun).name == "mpirun" and job.ranks * job.threads > available_cores():
        launch.append("--oversubscribe")
    proc = subprocess.run(launch + [sys.executable, "-m", "sphysics_rough.studies.engine", "--run-job",
                                    str(run_dir / JOB_FILE)], env=env, capture_output=True, text=True)
    row = read_result(run_dir)
    if proc.returncode != 0 or row is None:
        row = empty_row(job, f"the run's {job.ranks} ranks ended with exit code {proc.returncode}: "
                             f"{proc.stderr.strip()[-1500:]}", "ProcessError")
        write_result(run_dir, row)
    return row


def _run_job_as_rank(job: Job) -> dict:
    """One rank of a job launched on several (by _run_on_ranks): every rank builds the case and
    runs its block; rank 0 prepares the folder, computes the metrics from the files and writes the
    row. (A job on ranks starts again from the beginning after a kill: no resume of its attempt.)"""
    MPI = extras.module("mpi4py.MPI", "mpi", "a sweep with --ranks")
    from ..core._binding import set_num_threads
    from ..core.simulation import Simulation

    comm = MPI.COMM_WORLD
    root = comm.Get_rank() == 0
    run_dir = Path(job.run_dir)
    if root:
        for stale in ("snapshots", "diagnostics.h5", RESULT_FILE, "checkpoint.h5"):
            p = run_dir / stale
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    comm.Barrier()
    set_num_threads(int(job.threads))
    row = empty_row(job)
    sim = None
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        cfg = CaseConfig.from_dict(job.config)
        until = job.until if job.until is not None else cfg.time.end_time
        sim = Simulation(cfg)
        sim.start_parallel(comm)
        diag = sim.run(until=until, output_every=job.output_every, output_dir=run_dir, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        row.update(status="ok", wall_s=wall, cpu_s=cpu, particle_steps_per_s=sim.n_particles * sim.step / wall)
        if root:
            row.update(_job_metrics(job, cfg, run_dir, diag))
    except Exception as exc:   # a blow-up is a result (every rank raises it at the same step)
        row.update(error=str(exc), error_type=type(exc).__name__, failure=_failure(exc),
                   wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - cpu0)
    if sim is not None:
        row.update(particles=sim.n_particles, fluid=int(sim.initial.n_fluid), steps=sim.step, simulated_s=sim.time,
                   ranks=job.ranks)
    if root:
        row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        write_result(run_dir, row)
    return row


def _what_runs(cfg: CaseConfig) -> dict:
    """A configuration without its variant tables ([quick], [presets]: they are not what runs)."""
    return {k: v for k, v in cfg.to_dict().items() if k not in ("quick", "presets")}


def _resumable_checkpoint(run_dir: Path, job: Job) -> dict | None:
    """The checkpoint that a killed earlier attempt of ``job`` left in its folder (periodic, every
    time.checkpoint_every wall seconds), when it is of this very configuration and the job has no
    result yet; else None (the job starts from the beginning)."""
    from ..core import checkpoint

    path = checkpoint.checkpoint_path(run_dir)
    if not path.is_file() or (run_dir / RESULT_FILE).exists():
        return None
    try:
        ckpt = checkpoint.read_checkpoint(path)
        same = _what_runs(checkpoint.config_of(ckpt)) == _what_runs(CaseConfig.from_dict(job.config))
    except (OSError, ValueError, KeyError):   # unreadable or of another case: start again
        return None
    return ckpt if same else None


def _failure(exc: Exception) -> str:
    """What kind of failure a row records: "simulation" (the core stopped the run: a blow-up,
    a density outside the window, a particle out of the domain, a collapsing step), "input" (a
    value the validation refused) or "error" (anything else: a bug, a full disk)."""
    from ..errors import SimulationError
    if isinstance(exc, SimulationError):
        return "simulation"
    return "input" if isinstance(exc, ValueError) else "error"


def _advance_in_chunks(sim, until: float, job: Job) -> pd.DataFrame:
    chunks = max(1, job.chunks)
    max_steps = job.max_steps if job.max_steps is not None else 2 ** 31 - 1
    sim.record_diagnostics()
    for k in range(1, chunks + 1):
        sim.advance(until * k / chunks, max_steps - sim.step)
        sim.record_diagnostics()
        if sim.step >= max_steps:
            break
    return sim.diagnostics()


# -- executors -------------------------------------------------------------------------------------
class InlineExecutor:
    """Runs the jobs one after another in this process."""

    def run(self, jobs: list[Job], on_row: Callable[[dict], None], progress: bool = False) -> None:
        for k, job in enumerate(jobs, 1):
            if progress:
                print(f"[{k}/{len(jobs)}] {job.label} ...", file=sys.stderr, flush=True)
            on_row(run_job(job))


class SubprocessExecutor:
    """Runs each job in its own Python process (``python -m sphysics_rough.studies.engine --run-job``),
    with OMP_NUM_THREADS = the job's threads: a crash of one run cannot take the study down, and
    every run starts from a fresh process (timings and memory per run)."""

    def run(self, jobs: list[Job], on_row: Callable[[dict], None], progress: bool = False) -> None:
        for k, job in enumerate(jobs, 1):
            if job.run_dir is None:
                raise ValueError(f"job {job.label!r} has no run folder: a subprocess job needs one for its result")
            run_dir = Path(job.run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
            io.write_json(run_dir / JOB_FILE, job.to_dict(), indent=1)
            env = dict(os.environ, OMP_NUM_THREADS=str(job.threads), MPLBACKEND="Agg")
            if progress:
                print(f"[{k}/{len(jobs)}] {job.label} ...", file=sys.stderr, flush=True)
            proc = subprocess.run([sys.executable, "-m", "sphysics_rough.studies.engine", "--run-job", str(run_dir / JOB_FILE)],
                                  env=env, capture_output=True, text=True)
            row = read_result(run_dir)
            if proc.returncode != 0 or row is None:
                row = empty_row(job, f"the run's process ended with exit code {proc.returncode}: "
                                     f"{proc.stderr.strip()[-1500:]}", "ProcessError")
                write_result(run_dir, row)
            if progress:
                print(f"    {row['status']}, wall {row['wall_s']:.1f} s" + (f": {row['error'][:200]}" if row["error"] else ""),
                      file=sys.stderr, flush=True)
            on_row(row)


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, threads: int = 1):
    """A dask.distributed Client: on the cluster at ``scheduler``, or on a new LocalCluster of
    ``workers`` single-threaded worker processes (default: cores // threads)."""
    extras.require("sweep", "sweeps and calibration (on Dask)")
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise ValueError(f"scheduler = {scheduler!r}: no Dask scheduler answers there ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    if threads < 1:
        raise ValueError(f"threads = {threads!r} is out of range: must be >= 1")
    n = workers if workers is not None else max(1, available_cores() // threads)
    if n < 1:
        raise ValueError(f"workers = {n!r} is out of range: must be >= 1")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           env={"OMP_NUM_THREADS": str(threads)})
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class DaskExecutor:
    """Runs the jobs on Dask: on ``client``, else on the cluster at ``scheduler``, else on a new
    LocalCluster of ``workers`` processes (default: cores // threads, at most one per job). A lost
    worker gives a failed row; progress (done, running, queued, ETA) goes to stderr."""

    def __init__(self, client=None, scheduler: str | None = None, workers: int | None = None, threads: int = 1,
                 name: str = "study") -> None:
        self.client, self.scheduler, self.workers, self.threads, self.name = client, scheduler, workers, threads, name

    def run(self, jobs: list[Job], on_row: Callable[[dict], None], progress: bool = False) -> None:
        if not jobs:
            return
        if self.client is not None:
            self._execute(self.client, jobs, on_row, progress)
            return
        # a job on several ranks occupies threads x ranks cores (its own mpirun)
        per_job = self.threads * max(1, max((job.ranks for job in jobs), default=1))
        n = self.workers if self.workers is not None else min(len(jobs), max(1, available_cores() // per_job))
        with dask_client(self.scheduler, n, self.threads) as client:
            self._execute(client, jobs, on_row, progress)

    def _execute(self, client, jobs: list[Job], on_row, progress: bool) -> None:
        from distributed import wait

        futures = {client.submit(run_job, job.to_dict(), key=f"sph-run-{job.hash or job.label}", pure=False,
                                 retries=0): job for job in jobs}
        pending = set(futures)
        started, finished, failed = time.perf_counter(), 0, 0

        def report():
            if not progress:
                return
            ours = {f.key for f in pending}
            # tasks handed to a worker, at most one per worker thread actually runs
            assigned = sum(1 for keys in client.processing().values() for k in keys if k in ours)
            running = min(assigned, sum(client.nthreads().values()))
            elapsed = time.perf_counter() - started
            eta = elapsed / finished * len(pending) if finished else float("nan")
            print(f"{self.name}: {finished}/{len(jobs)} done ({failed} failed), {running} running, "
                  f"{len(pending) - running} queued; elapsed {_fmt_s(elapsed)}, ETA {_fmt_s(eta)}",
                  file=sys.stderr, flush=True)

        report()
        while pending:
            try:
                done, _ = wait(list(pending), timeout=10, return_when="FIRST_COMPLETED")
            except TimeoutError:
                report()
                continue
            for fut in done:
                pending.discard(fut)
                job = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:   # the worker process died (e.g. a crash in the core)
                    row = empty_row(job, f"worker lost: {type(exc).__name__}: {exc}", "WorkerLost")
                    if job.run_dir is not None:
                        write_result(job.run_dir, row)
                finished += 1
                failed += row["status"] != "ok"
                on_row(row)
                fut.release()
            report()


# -- a study -----------------------------------------------------------------------------------------
def recorded(jobs: list[Job], done: Callable[[Job, dict], bool] | None = None) -> dict[int, dict]:
    """The rows already recorded in the jobs' folders that ``done(job, row)`` accepts (default:
    status "ok"), by the job's index: what a study does not run again."""
    done = done or (lambda job, row: row.get("status") == "ok")
    out = {}
    for k, job in enumerate(jobs):
        row = read_result(job.run_dir)
        if row is not None and done(job, row):
            out[k] = row
    return out


def run_study(jobs: Iterable[Job], executor, *, done: Callable[[Job, dict], bool] | None = None,
              on_row: Callable[[Job, dict], None] | None = None, progress: bool = False) -> list[dict]:
    """Runs the jobs that have no accepted result yet and returns every job's row, in plan order.
    ``done(job, row)`` decides whether a recorded row stands (default: status "ok"); ``on_row``
    sees each row as it arrives (and the recorded ones first), e.g. to rewrite a table."""
    jobs = list(jobs)
    rows = recorded(jobs, done)
    todo = [k for k in range(len(jobs)) if k not in rows]
    if on_row is not None:
        for k in sorted(rows):
            on_row(jobs[k], rows[k])
    by_key = {(jobs[k].hash or jobs[k].label): k for k in todo}

    def arrived(row: dict) -> None:
        k = by_key[row.get("hash") or row.get("label")]
        rows[k] = row
        if on_row is not None:
            on_row(jobs[k], row)

    for k in [k for k in todo if jobs[k].error]:   # found invalid by the plan: recorded without an executor
        arrived(run_job(jobs[k]))
    executor.run([jobs[k] for k in todo if not jobs[k].error], arrived, progress)
    return [rows[k] for k in range(len(jobs))]


def main(argv: list[str] | None = None) -> int:
    """``python -m sphysics_rough.studies.engine --run-job JOB.json``: one job, for SubprocessExecutor."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] != "--run-job":
        print("usage: python -m sphysics_rough.studies.engine --run-job JOB.json", file=sys.stderr)
        return 2
    run_job(Job.from_dict(json.loads(Path(argv[1]).read_text())))   # (its row goes to result.json)
    return 0


__all__ = ["Job", "run_job", "run_study", "InlineExecutor", "SubprocessExecutor", "DaskExecutor", "dask_client",
           "available_cores", "read_result", "recorded", "write_result", "empty_row", "RESULT_FILE",
           "code_version", "same_code", "code_change_note"]

if __name__ == "__main__":
    sys.exit(main())
