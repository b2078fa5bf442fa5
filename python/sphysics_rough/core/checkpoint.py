"""Checkpoints of a run and its bitwise-identical continuation.

A checkpoint (``RUN/checkpoint.h5``, replaced atomically: temporary file, fsync, rename) holds
everything the core carries from one step to the next, in the core's own (cell-sorted) order:

- every per-particle array (state, rates, start-of-step copies, SPS stress, ids);
- the positions at the last neighbour-list build: binning them again reproduces the list
  and the particle order exactly (``sph_neighbours.grid_restore_list``), so the pair sums of
  the continued run add up in the same order;
- the clock (time, step, next and last dt; the Shepard and boundary-update cadence follow
  from the step count);
- the run's schedule (next output time, output interval, end time, wall time so far), the
  diagnostics rows so far and the resolved case TOML;
- with probes: their schedule (index and time of the next sample) and each wave probe's
  low-pass filter memory, taken after the pending samples were stored in probes.h5.

Resuming (:func:`resume`) rebuilds the case from that TOML, overwrites the core's arrays and
removes what the interrupted run wrote after its checkpoint (later snapshots, probe samples of
later steps, temporary files), so the continued run's outputs follow on without gaps or
duplicates.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from . import io, probes
from ..model import core_manifest
from ..model.config import CaseConfig, tomllib

CHECKPOINT_NAME = "checkpoint.h5"
#: 2: adds the probe state (group "probes"); version 1 files are read for cases without probes.
#: 3: a SHA-256 of every array (dataset attribute "sha256") and of the scalar attributes
#: ("attrs_sha256"), verified on reading: a flipped byte is an error, not a silent resume.
FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
_HASHED_ATTRS = ("format_version", "case_toml", "dim", "n", "time", "step", "dt", "dt_last", "next_output",
                 "output_every", "until", "wall_time")


def _digest(array) -> str:
    a = np.ascontiguousarray(array)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def _canonical(value) -> str:
    """One text per value whatever numpy or h5py hands back (np.float64 vs float, bytes vs str)."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, (np.floating, float)):
        return float(value).hex()
    if isinstance(value, (np.integer, int)):
        return str(int(value))
    return str(value)


def _attrs_digest(attrs) -> str:
    text = "\n".join(f"{k}={_canonical(attrs[k])}" for k in _HASHED_ATTRS if k in attrs)
    return hashlib.sha256(text.encode()).hexdigest()


def _attrs_digest_repr(attrs) -> str:
    """The first format-3 files (2026-12-16, before the canonical form) hashed the values' repr:
    still accepted, so that their runs resume."""
    text = "\n".join(f"{k}={attrs[k]!r}" for k in _HASHED_ATTRS if k in attrs)
    return hashlib.sha256(text.encode()).hexdigest()


def _dataset(group, name: str, data) -> None:
    ds = group.create_dataset(name, data=data)
    ds.attrs["sha256"] = _digest(ds[()])


def _checked(ds, path: Path, hashed: bool = False):
    """A dataset's values, verified against its stored SHA-256. ``hashed``: the format writes one
    for every dataset (version 3), so a missing hash is refused: removing the attribute must not
    turn the check off."""
    data = ds[()]
    want = ds.attrs.get("sha256")
    if want is None and hashed:
        raise ValueError(f"checkpoint {path}: dataset {ds.name} has no SHA-256 attribute, which every "
                         f"format_version 3 checkpoint writes: the file was altered; resume from a copy, "
                         f"or start the run again")
    if want is not None:
        want = want.decode() if isinstance(want, bytes) else str(want)
        if _digest(data) != want:
            raise ValueError(f"checkpoint {path}: dataset {ds.name} fails its SHA-256 check: the file is "
                             f"corrupted; resume from a copy, or start the run again")
    return data

#: Every per-particle array of a run's state (the core manifest's particle arrays: all of particles_t
#: except the permutation scratch and the pair loop's packed records, rewritten at every evaluation).
PARTICLE_ARRAYS = tuple(a.name for a in core_manifest.PARTICLE_ARRAYS if a.checkpoint == "required")
#: Arrays added since the format was fixed: written, read where the file has them (an older
#: checkpoint restores without them: the drag of the budget is then NaN until the next step; the
#: quadratic SPS stress and the resolved-stress averages, off in every earlier run, stay zero).
OPTIONAL_ARRAYS = tuple(a.name for a in core_manifest.PARTICLE_ARRAYS if a.checkpoint == "optional")


class RunInterrupted(Exception):
    """A run stopped by SIGINT/SIGTERM after writing a checkpoint it can be resumed from."""

    def __init__(self, signum: int, checkpoint: Path, time: float, step: int) -> None:
        self.signum, self.checkpoint, self.time, self.step = signum, Path(checkpoint), time, step
        super().__init__(f"interrupted by signal {signum} at t = {time:.6g} s, step {step}: "
                         f"checkpoint written to {checkpoint}")


@dataclass
class Schedule:
    """Where the run loop stood when the checkpoint was taken."""

    next_output: float
    output_every: float
    until: float
    wall_time: float


def checkpoint_path(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINT_NAME


def write_checkpoint(sim, path: str | Path, schedule: Schedule) -> Path:
    """Writes the complete state of ``sim`` (a Simulation) to ``path`` atomically."""
    path = Path(path)
    arrays = sim.core_arrays(PARTICLE_ARRAYS + OPTIONAL_ARRAYS)
    size = (sum(np.asarray(v).nbytes for v in arrays.values()) + 8 * sim.config.dim * sim.n_particles
            + 16 * sim.diagnostics().size + 256 * 1024)   # (+ the neighbour reference, diagnostics, attributes)
    with io.atomic_h5(path, size_hint=size) as fh:
        fh.attrs["format_version"] = FORMAT_VERSION
        fh.attrs["case_toml"] = sim.config.to_toml()
        fh.attrs["dim"] = int(sim.config.dim)
        fh.attrs["n"] = int(sim.n_particles)
        for key, value in sim.core_clock().items():
            fh.attrs[key] = value
        for key in ("next_output", "output_every", "until", "wall_time"):
            fh.attrs[key] = float(getattr(schedule, key))
        fh.attrs["attrs_sha256"] = _attrs_digest({k: fh.attrs[k] for k in fh.attrs})
        grp = fh.create_group("particles")
        for name, view in arrays.items():
            _dataset(grp, name, np.asarray(view))
        ref = sim.neighbour_reference()
        if ref is not None:
            _dataset(fh, "neighbour_reference", ref)
        if sim.probes is not None:   # stores the pending samples first: the file then holds them all
            pstate = sim.probes.state()
            pgrp = fh.create_group("probes")
            pgrp.attrs["next_k"] = pstate["next_k"]
            pgrp.attrs["next_time"] = pstate["next_time"]
            _dataset(pgrp, "fstate", pstate["fstate"])
            _dataset(pgrp, "fstarted", pstate["fstarted"])
        diag = sim.diagnostics()
        dgrp = fh.create_group("diagnostics")
        dgrp.attrs["columns"] = list(diag.columns)
        for col in diag.columns:
            _dataset(dgrp, col, diag[col].to_numpy())
    return path


def read_checkpoint(path: str | Path) -> dict:
    """The contents of a checkpoint file as plain Python and numpy objects."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no checkpoint at {path}: a run writes one every time.checkpoint_every "
                         f"seconds of wall time, at the end and when interrupted")
    try:
        fh = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"checkpoint {path} cannot be read (HDF5: {exc}): the file is damaged or not a "
                         f"checkpoint") from None
    with fh:
        version = int(fh.attrs.get("format_version", -1))
        if version not in READABLE_VERSIONS:
            raise ValueError(f"checkpoint {path} has format_version = {version}: this version reads "
                             f"{', '.join(map(str, READABLE_VERSIONS))}")
        attrs = {k: fh.attrs[k] for k in fh.attrs}
        hashed = version >= 3
        if hashed and "attrs_sha256" not in attrs:
            raise ValueError(f"checkpoint {path} has no attrs_sha256 attribute, which every format_version 3 "
                             f"checkpoint writes: the file was altered; resume from a copy, or start the run again")
        if "attrs_sha256" in attrs:
            want = attrs["attrs_sha256"]
            want = want.decode() if isinstance(want, bytes) else str(want)
            if want not in (_attrs_digest(attrs), _attrs_digest_repr(attrs)):
                raise ValueError(f"checkpoint {path}: its attributes (time, step, case, ...) fail their SHA-256 "
                                 f"check: the file is corrupted")
        missing = [name for name in PARTICLE_ARRAYS if name not in fh.get("particles", {})]
        if missing or "diagnostics" not in fh:
            raise ValueError(f"checkpoint {path} is incomplete: no {', '.join(missing) or 'diagnostics'}")
        arrays = {name: _checked(fh["particles"][name], path, hashed) for name in PARTICLE_ARRAYS}
        arrays.update({name: _checked(fh["particles"][name], path, hashed) for name in OPTIONAL_ARRAYS
                       if name in fh["particles"]})
        n = int(attrs["n"])
        short = [name for name, a in arrays.items() if a.shape[-1] != n]
        if short:
            raise ValueError(f"checkpoint {path}: arrays {', '.join(short)} do not hold n = {n} particles")
        ref = _checked(fh["neighbour_reference"], path, hashed) if "neighbour_reference" in fh else None
        dgrp = fh["diagnostics"]
        cols = [c.decode() if isinstance(c, bytes) else str(c) for c in dgrp.attrs["columns"]]
        diag = pd.DataFrame({c: _checked(dgrp[c], path, hashed) for c in cols})
        pstate = None
        if "probes" in fh:
            pg = fh["probes"]
            pstate = {"next_k": int(pg.attrs["next_k"]), "next_time": float(pg.attrs["next_time"]),
                      "fstate": _checked(pg["fstate"], path, hashed),
                      "fstarted": _checked(pg["fstarted"], path, hashed)}
    toml = attrs["case_toml"]
    return {"attrs": attrs, "arrays": arrays, "neighbour_reference": ref, "diagnostics": diag,
            "case_toml": toml.decode() if isinstance(toml, bytes) else str(toml), "probes": pstate}


def config_of(ckpt: dict) -> CaseConfig:
    """The resolved configuration the checkpointed run used. Parameters added since it was
    written take the value that reproduces the old run (not the new default): a resume
    continues the physics it started with."""
    data = tomllib.loads(ckpt["case_toml"])
    physics = data.setdefault("physics", {})
    physics.setdefault("sps_side_walls", False)   # (added 2026-12-16; earlier runs had no limit)
    return CaseConfig.from_dict(data)


def restore(sim, ckpt: dict) -> Schedule:
    """Overwrites the state of a freshly set-up Simulation of the same case with a checkpoint."""
    a = ckpt["attrs"]
    # against the stored case as config_of reads it (an older run's file lacks the parameters added
    # since, which config_of fills with the values that reproduce it)
    if sim.config.to_toml() not in (ckpt["case_toml"], config_of(ckpt).to_toml()):
        raise ValueError("the checkpoint was written by a different case configuration: resume it with "
                         "the configuration stored in the checkpoint (checkpoint.config_of)")
    if int(a["n"]) != sim.n_particles or int(a["dim"]) != sim.config.dim:
        raise ValueError(f"the checkpoint holds {int(a['n'])} particles in {int(a['dim'])}D, the simulation "
                         f"{sim.n_particles} in {sim.config.dim}D")
    sim.restore_core(ckpt["arrays"], a, ckpt["neighbour_reference"])
    if sim.probes is not None:
        if ckpt.get("probes") is None:
            raise ValueError("the checkpoint holds no probe state (format_version 1): a case with [probes] "
                             "cannot continue its probe record from it; start the run again")
        sim.probes.restore_state(ckpt["probes"], int(a["step"]))
    schedule = Schedule(next_output=float(a["next_output"]), output_every=float(a["output_every"]),
                        until=float(a["until"]), wall_time=float(a["wall_time"]))
    sim.restore_run(ckpt["diagnostics"], schedule)
    return schedule


def clean_after(run_dir: str | Path, step: int) -> list[Path]:
    """Removes what an interrupted run wrote after its checkpoint at ``step``: later (or failed)
    snapshots, the probe samples of later steps (probes.h5 is cut back, not removed) and
    temporary files left by a kill. Returns the removed paths."""
    run_dir = Path(run_dir)
    removed = []
    for folder in (run_dir, run_dir / "snapshots"):
        if not folder.is_dir():
            continue
        for p in folder.glob(".*.tmp"):
            p.unlink()
            removed.append(p)
    for p in sorted((run_dir / "snapshots").glob("snap_*.h5")) if (run_dir / "snapshots").is_dir() else []:
        stem = p.stem[len("snap_"):]
        if stem.endswith("_failed") or int(stem) > step:
            p.unlink()
            removed.append(p)
    if (run_dir / probes.FILE_NAME).is_file():
        probes.truncate_after(run_dir / probes.FILE_NAME, step)
    return removed


def check_case_name(ckpt: dict, expected_name: str, run_dir: str | Path) -> None:
    """Refuses (ValueError) a checkpoint of another case than ``expected_name``."""
    stored = config_of(ckpt).name
    if stored != expected_name:
        raise ValueError(f"{run_dir} holds a run of case {stored!r}, not {expected_name!r}: nothing was changed "
                         f"there (resume it as: {stored} --resume {run_dir})")


class Checkpointer:
    """Decides when the run loop writes a checkpoint: every ``every`` seconds of wall time
    (0: at every output), at the end of the run and when a stop signal arrived."""

    def __init__(self, run_dir: str | Path, every: float) -> None:
        self.path = checkpoint_path(run_dir)
        self.every = float(every)
        self.last_wall = 0.0

    def due(self, wall: float, at_output: bool) -> bool:
        if self.every == 0.0:
            return at_output
        return wall - self.last_wall >= self.every

    def write(self, sim, schedule: Schedule) -> Path:
        self.last_wall = schedule.wall_time
        return write_checkpoint(sim, self.path, schedule)


class StopSignals:
    """While active, SIGINT and SIGTERM only set ``signum`` (the run loop then checkpoints
    and stops); the previous handlers come back on exit."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.signum: int | None = None
        self._old = {}

    def __enter__(self):
        import signal
        import threading

        if self.enabled and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def __exit__(self, *exc) -> None:
        import signal

        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old = {}


def exit_code(signum: int) -> int:
    """The shell's convention for a process ended by a signal."""
    return 128 + int(signum)


__all__ = ["CHECKPOINT_NAME", "Checkpointer", "RunInterrupted", "Schedule", "StopSignals", "check_case_name",
           "checkpoint_path",
           "clean_after", "config_of", "exit_code", "read_checkpoint", "restore", "write_checkpoint"]
