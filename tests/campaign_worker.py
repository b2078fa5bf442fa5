"""The fault injector's worker (tests/test_reliability_campaign.py): a Python process that has
imported the package once and forks one child per job, so that a job costs a fork, not an
interpreter start and the imports (about 1 s each, most of a tiny run).

Protocol: one JSON job per line on stdin, one JSON reply per line on stdout, one job at a time.

- ``{"kind": "run", "argv": [...], "stdout": PATH, "stderr": PATH, ...}``: the child runs the
  command line of ``python -m sphysics_rough.case`` (``case.main(argv)``) and ends as that
  command does (``sys.exit`` at the top level of this script: the interpreter's own clean-up,
  h5py's and HDF5's included, runs as after a real command, so that a crash at exit shows). Its
  figures are not drawn (``make_figures`` closes the probe file only, as the real one does
  first): they take seconds and write no run output. Options:
  ``fsize``: RLIMIT_FSIZE of the child in bytes (set in the child before anything runs, as a
  ``preexec_fn`` would; Python ignores SIGXFSZ, so a write past it fails with EFBIG);
  ``signal_at``: [signum, seconds]: the worker sends the signal that long after the fork;
  ``kill_point``: {"file", "phase", "index", "signal"}: the child sends itself the signal at the
  ``index``-th time (from 0) it reaches ``phase`` of a write of ``file`` (see KILL_PHASES); with
  "fsize" instead of "signal", it sets that file-size limit there (a disk that fills mid-run);
  ``counts``: a path where the child writes how often it reached each (file, phase).
- ``{"kind": "warm", "paths": [RUN, ...]}``: the worker itself reads those folders once (no fork),
  so that the readers' lazy imports are done before the forks.
- ``{"kind": "verify", "out": RUN, "reference": RUN or null, "result": PATH}``: the child checks
  that every file in RUN opens (h5py on every .h5, xarray on probes.h5 and its groups, the
  package's readers; not with ``"readers": false``) and, with a reference, that RUN's outputs
  equal the reference's bitwise and that no temporary file is left (not with
  ``"temporaries": false``); it writes {"problems": [...], "files": n} to PATH.

Reply: ``{"exit": code (negative: killed by that signal), "wall": seconds}``.
"""
from __future__ import annotations

import json
import os
import signal
import sys
import time

# what the children use, imported once here (no thread is started by any of these imports)
import h5py  # noqa: F401
import numpy as np
import sphysics_rough.case as case
from sphysics_rough.core import checkpoint, io, probes, simulation  # noqa: F401

try:
    import h5netcdf  # noqa: F401
    import xarray
except ImportError:   # (the xarray extra is optional: its checks are then skipped)
    xarray = None

#: (file, phase) pairs a kill point can name: "data" is a written temporary file not yet renamed
#: (at its fsync), "rename" the rename onto the output; probes.h5: "rows" inside the twin's HDF5
#: write (the file open for writing, half its datasets extended), "link" and "replace" the two
#: steps of the swap
KILL_PHASES = [(f, p) for f in ("checkpoint", "snapshot", "diagnostics", "case", "export") for p in ("data", "rename")] + [
    ("probes", "rows"), ("probes", "link"), ("probes", "replace")]


def _kind(path) -> str | None:
    path = os.fsdecode(path)
    name = os.path.basename(path).lstrip(".")
    if os.path.basename(os.path.dirname(path)) == "xdmf" or name.startswith("particles.xdmf"):
        return "export"   # (the ParaView files the command writes after the run)
    for word, kind in (("checkpoint.h5", "checkpoint"), ("snap_", "snapshot"), ("diagnostics.h5", "diagnostics"),
                       ("case.toml", "case"), ("probes.h5", "probes")):
        if name.startswith(word):
            return kind
    return None


def _install_hooks(point: dict | None, counts_path: str | None) -> None:
    """Counts the write phases the run reaches and fires the kill point (in this child only)."""
    counts: dict[str, int] = {}

    def reached(kind, phase, before=None) -> None:
        if kind is None:
            return
        key = f"{kind}:{phase}"
        k = counts.get(key, 0)
        counts[key] = k + 1
        if point and point["file"] == kind and point["phase"] == phase and point["index"] == k:
            if point.get("fsize"):   # the disk fills from here on: a file-size limit from this moment
                import resource
                resource.setrlimit(resource.RLIMIT_FSIZE, (int(point["fsize"]), int(point["fsize"])))
                return
            if before is not None:
                before()
            os.kill(os.getpid(), int(point["signal"]))

    real_replace, real_fsync, real_link, real_rows = os.replace, os.fsync, os.link, probes._append_rows

    def replace(src, dst, **kw):
        name = os.path.basename(os.fsdecode(src))
        if name.endswith(".swap.tmp"):
            pass   # (the second rename of a probe swap: the old file back as the twin)
        elif name.endswith(".shadow.tmp"):
            reached("probes", "replace")
        else:
            reached(_kind(dst), "rename")
        return real_replace(src, dst, **kw)

    def fsync(fd):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            target = ""
        if target.endswith(".tmp") and not target.endswith(".shadow.tmp"):
            reached(_kind(target), "data")
        return real_fsync(fd)

    def link(src, dst, **kw):
        reached(_kind(src), "link")
        return real_link(src, dst, **kw)

    def rows(fh, values, n0, held):
        if point and point.get("signal") == signal.SIGKILL and point["file"] == "probes" and point["phase"] == "rows":
            half = dict(list(values.items())[:max(1, len(values) // 2)])
            reached("probes", "rows", before=lambda: real_rows(fh, half, n0, held))   # (dies with the file open)
        else:
            reached("probes", "rows")
        return real_rows(fh, values, n0, held)

    os.replace, os.fsync, os.link, probes._append_rows = replace, fsync, link, rows
    if counts_path:
        import atexit
        atexit.register(lambda: open(counts_path, "w").write(json.dumps(counts)))


def _no_figures(cfg, run_dir, sim):
    if sim.probes is not None:
        sim.probes.close()
    return []


def run_child(job: dict) -> None:
    for fd, path in ((1, job["stdout"]), (2, job["stderr"])):
        target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(target, fd)
        os.close(target)
    if job.get("fsize"):
        import resource
        resource.setrlimit(resource.RLIMIT_FSIZE, (int(job["fsize"]), int(job["fsize"])))
    _install_hooks(job.get("kill_point"), job.get("counts"))
    case.make_figures = _no_figures
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)
    sys.argv = ["sphysics_rough.case"] + list(job["argv"])   # as the program (its exit handling too)
    sys.exit(case.main())


# -- verification --------------------------------------------------------------------------------
def _read_all(path, problems: list) -> None:
    try:
        with h5py.File(path, "r") as fh:
            fh.visititems(lambda name, obj: obj[()] if isinstance(obj, h5py.Dataset) else None)
    except Exception as exc:   # (any failure to read is a finding)
        problems.append(f"h5py cannot read {path}: {type(exc).__name__}: {exc}")


def _readers(out, problems: list) -> int:
    from pathlib import Path
    from sphysics_rough.model.config import CaseConfig
    out = Path(out)
    files = sorted(out.rglob("*.h5"))
    for path in files:
        _read_all(path, problems)
    checks = []
    if (out / "probes.h5").is_file():
        checks.append(("read_probes", lambda: probes.read_probes(out)))
        if xarray is not None:
            def xr_open():
                for group in (None, "velocity", "wave", "pressure"):
                    with xarray.open_dataset(out / "probes.h5", engine="h5netcdf", group=group) as ds:
                        ds.load()
            checks.append(("xarray probes.h5", xr_open))
    if (out / "diagnostics.h5").is_file():
        checks.append(("read_diagnostics", lambda: io.read_diagnostics(out)))
    if (out / "snapshots").is_dir():
        checks.append(("read_snapshot", lambda: [io.read_snapshot(p) for p in io.list_snapshots(out).path]))
    if checkpoint.checkpoint_path(out).is_file():
        checks.append(("read_checkpoint", lambda: checkpoint.read_checkpoint(checkpoint.checkpoint_path(out))))
    if (out / "case.toml").is_file():
        checks.append(("case.toml", lambda: CaseConfig.from_toml(out / "case.toml", resolved=True)))
    for name, check in checks:
        try:
            check()
        except Exception as exc:
            problems.append(f"{name} fails on {out}: {type(exc).__name__}: {exc}")
    return len(files)


def _same_outputs(out, ref, problems: list, temporaries: bool = True) -> None:
    """The outputs of a resumed (or finished) run against the uninterrupted one, bitwise."""
    from pathlib import Path
    out, ref = Path(out), Path(ref)
    try:
        sa, sb = io.list_snapshots(ref), io.list_snapshots(out)
        if list(sa.step) != list(sb.step):
            problems.append(f"snapshot steps differ: {list(sb.step)} vs the reference's {list(sa.step)}")
            return
        last_a, last_b = io.read_snapshot(sa.path.iloc[-1]), io.read_snapshot(sb.path.iloc[-1])
        if not last_a.equals(last_b):
            problems.append(f"the final snapshot {Path(sb.path.iloc[-1]).name} differs from the reference's")
        for pa, pb in zip(sa.path, sb.path):
            if not io.read_snapshot(pa).equals(io.read_snapshot(pb)):
                problems.append(f"snapshot {Path(pb).name} differs from the reference's")
        da, db = io.read_diagnostics(ref), io.read_diagnostics(out)
        for col in da.columns:
            if col not in ("wall_time", "particle_steps_per_s") and not np.array_equal(
                    da[col].to_numpy(), db[col].to_numpy(), equal_nan=True):
                problems.append(f"diagnostics column {col} differs from the reference's")
        if (ref / "probes.h5").is_file():
            pa, pb = probes.read_probes(ref), probes.read_probes(out)
            if not (np.array_equal(pa.time, pb.time) and np.array_equal(pa.step, pb.step)):
                problems.append(f"probe sample times differ: {len(pb.time)} vs the reference's {len(pa.time)}")
            else:
                for kind, group in pa.groups.items():
                    for value, series in group.values.items():
                        if not np.array_equal(series, pb[kind].values[value], equal_nan=True):
                            problems.append(f"probes {kind}/{value} differ from the reference's")
        # (a kill inside the ParaView export after the run leaves its temporary file in xdmf/: the
        # run is complete, and a resume of a complete run touches nothing)
        left = [p.name for p in out.rglob("*.tmp") if p.parent.name != "xdmf" and ".particles.xdmf." not in p.name]
        if left and temporaries:
            problems.append(f"temporary files left after the resumed run: {left}")
    except Exception as exc:
        problems.append(f"comparison with the reference fails: {type(exc).__name__}: {exc}")


def verify_child(job: dict) -> None:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)
    problems: list[str] = []
    files = _readers(job["out"], problems) if os.path.isdir(job["out"]) and job.get("readers", True) else 0
    if job.get("reference"):
        _same_outputs(job["out"], job["reference"], problems, job.get("temporaries", True))
    with open(job["result"], "w") as fh:
        json.dump({"problems": problems, "files": files}, fh)
    os._exit(0)   # (a reader, not the command: the interpreter's clean-up of this big process is skipped)


# -- the worker loop -----------------------------------------------------------------------------
def _wait(pid: int, signal_at, t0: float) -> int:
    """Waits for the child, sending ``signal_at`` = [signum, seconds] on time; its exit status."""
    sent = signal_at is None
    while True:
        done, status = os.waitpid(pid, 0 if sent else os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if not sent and time.monotonic() - t0 >= float(signal_at[1]):
            os.kill(pid, int(signal_at[0]))
            sent = True
        elif not sent:
            time.sleep(min(0.002, max(0.0, float(signal_at[1]) - (time.monotonic() - t0))))


def warm(paths) -> None:
    """Reads run folders in this process, so that what the readers import when first used (xarray
    loads much of itself lazily, about 1 s) is imported once, before the forks."""
    for path in paths:
        _readers(path, [])
    import gc
    gc.freeze()   # (the objects so far stay out of the children's collections: fewer copied pages)


JOB = None
STOPS = {signal.SIGINT, signal.SIGTERM}
for line in sys.stdin:
    spec = json.loads(line)
    if spec["kind"] == "warm":
        warm(spec["paths"])
        print(json.dumps({"exit": 0, "wall": 0.0}), flush=True)
        continue
    sys.stdout.flush()
    sys.stderr.flush()
    # a signal that comes before the child has its output files waits until it runs the command
    signal.pthread_sigmask(signal.SIG_BLOCK, STOPS)
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        JOB = spec
        break
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPS)
    code = _wait(pid, spec.get("signal_at"), t0)
    print(json.dumps({"exit": code, "wall": time.monotonic() - t0}), flush=True)

if JOB is not None:   # the child
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    (run_child if JOB["kind"] == "run" else verify_child)(JOB)
