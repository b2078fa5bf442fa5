"""Virtual instruments: the run-time probes of a case (sampled in the Fortran core,
fortran/sph_probes.f90) and their HDF5 file ``RUN/probes.h5``.

The core samples at the end of the first step at or after each scheduled time
``start + k * interval`` and records that step's actual time (the sampling never changes the
time step or the particles: runs with and without probes are bitwise identical). The samples
wait in a core buffer; the run loop takes them after every call into the core and appends them
to ``probes.h5``. The file is never held open and never written in place: every flush appends
the new rows to a hidden twin of the file (``.probes.h5.shadow.tmp``, the same samples one flush
behind), closes it and renames it onto ``probes.h5`` (the old ``probes.h5`` becomes the twin and
gets the rows at the next flush). ``probes.h5`` is therefore at every instant a complete, closed
HDF5 file holding every sample of the last flush: readable by any HDF5 reader (plain h5py,
xarray, h5dump) while the run goes on and after whatever stopped it (an error, SIGKILL, a full
disk), with no consistency flag to clear. Read it with :func:`read_probes`. The file keeps to
HDF5's 1.8-1.10 format range as the other outputs (io.LIBVER), so that HDF5 1.10 tools and
netCDF-4 (h5dump, ncdump) read it, and to the CF conventions with groups (``Conventions``), so that
``xarray.open_dataset(path, engine="h5netcdf", group="velocity")`` gives labelled data with a time
coordinate (``.sel(time=...)``) and the probe positions as coordinates.

Checkpoints (sphysics_rough.core.checkpoint) carry the probes' own state (:meth:`ProbeRecorder.state`:
the index of the next scheduled sample and each wave probe's low-pass memory), taken after the
pending samples were stored. A resumed run continues ``probes.h5``: the rows after the
checkpoint's step are cut off (:func:`truncate_after`) and the new samples appended, so the
record equals the uninterrupted run's, with no gap and no duplicate. The file is (re)built on a
temporary file and renamed into place, as every output; a probes.h5 of an older version, written
in HDF5's SWMR mode and left flagged open-for-write by a killed writer, is read in SWMR mode and
rebuilt in the present format when a run continues it.

Layout of ``probes.h5`` (rows = samples, oldest first): one group per probe kind declared in
sphysics_rough.model.probe_kinds, with the positions and one dataset per declared value::

    attrs     dim, interval, start, volume_diameter, volume_height, lowpass_hz,
              surface_threshold, case, methods (text), Conventions, provenance
    time, step                     (m,)
    <kind>/time                    (m,)             the sample times again: each group's time
                                                    coordinate (netCDF groups do not inherit one)
    <kind>/x, (y,) z               (n,)             the probes' coordinates (CF auxiliary
                                                    coordinates of every value, wave: no z)
    velocity/position              (n_vel, dim)     sampling-volume centres [m]
    velocity/u, (v,) w             (m, n_vel)       volume-averaged velocity [m/s]
    velocity/coverage              (m, n_vel)       share of the volume inside the fluid
    wave/position                  (n_wave, dim-1)  horizontal positions [m]
    wave/eta                       (m, n_wave)      free-surface elevation z [m]
    wave/eta_lowpass               (m, n_wave)      the same, low-passed (= eta if off)
    pressure/position              (n_p, dim)       pressure probe points [m]
    pressure/p, pressure/colour    (m, n_p)         pressure [Pa], colour function
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from . import io
from ..model.config import CaseConfig
from .io import VELOCITY_NAMES
from ..model.probe_kinds import PROBE_KINDS, methods_text

FILE_NAME = "probes.h5"

METHODS = methods_text()


class ProbeRecorder:
    """Defines a case's probes in the core and moves their samples to memory or to probes.h5.

    The core holds the probes kind after kind, in the order of PROBE_KINDS, and one sample row
    of all their values; the declarations say which columns are whose."""

    def __init__(self, core, cfg: CaseConfig) -> None:
        pc = cfg.probes
        self.cfg = cfg
        self.dim = cfg.dim
        self.positions = {name: np.array(pc.points(name, cfg.dim), dtype=float).reshape(-1, kind.coords(cfg.dim))
                          for name, kind in PROBE_KINDS.items()}
        codes, points, self._blocks, col = [], [], [], 0
        for name, kind in PROBE_KINDS.items():
            n, nv = len(self.positions[name]), len(kind.values(cfg.dim))
            codes += [kind.code] * n
            points += list(self.positions[name])
            self._blocks.append((name, col, n, nv))
            col += n * nv
        self.n_probes = len(codes)
        self._core = core
        self._n_cols = core.probes_setup(codes, points, interval=pc.interval, start=pc.start,
                                         diameter=pc.volume_diameter, height=pc.volume_height,
                                         lowpass_hz=pc.lowpass_hz, surface_threshold=pc.surface_threshold)
        if self._n_cols != col:
            raise RuntimeError(f"the probe kinds' declarations give {col} values per sample, the core {self._n_cols}: "
                               f"sphysics_rough.model.probe_kinds and fortran/sph_probes.f90 disagree")
        self._path: Path | None = None             # probes.h5 once open() named it
        self._memory: list[dict] = []
        self._continue_step: int | None = None   # set by restore_state: open continues the file
        self._broken: OSError | None = None       # set when a write failed (see _append)
        self._rows = 0                             # samples in probes.h5
        self._shadow_ready = False                 # the twin exists (see _append)
        self._behind: list[dict] = []              # chunks in probes.h5 that the twin lacks
        self._chunk_bytes: list | None = None       # the growing datasets' chunks (see _room)
        self._unsynced = False                     # appends since the last fsync (see state)
        self.discard = False                       # a decomposed run's other ranks: rank 0 keeps the samples

    @classmethod
    def for_case(cls, core, cfg: CaseConfig) -> "ProbeRecorder | None":
        return cls(core, cfg) if cfg.probes.defined else None

    # -- file ---------------------------------------------------------------------------
    def open(self, path: str | Path) -> None:
        """Starts the probe file (replacing an earlier one), or, after :meth:`restore_state`,
        continues it from the checkpoint's step; samples taken so far go to it at once."""
        path = Path(path)
        if self._path is not None and self._path.resolve() == path.resolve():
            return   # a continued run appends to its file
        self.close()
        if self._continue_step is not None and path.is_file():
            truncate_after(path, self._continue_step)
        else:
            with io.atomic_h5(path, size_hint=256 * 1024) as fh:   # (a few kB)
                self._create_layout(fh)
        self._continue_step = None
        self._add_missing_kinds(path)
        with h5py.File(path, "r") as fh:
            self._rows = fh["time"].shape[0]
            growing = [ds for _, ds in _datasets(fh) if ds.chunks is not None and ds.maxshape[0] is None]
            # (rows per chunk, bytes per chunk) of every growing dataset (see _room)
            self._chunk_bytes = [(ds.chunks[0], int(np.prod(ds.chunks)) * ds.dtype.itemsize) for ds in growing]
        self._path, self._broken, self._shadow_ready, self._behind = path, None, False, []
        if self._memory:
            self._append(_concat(self._memory))
        self._memory = []

    def _create_layout(self, fh: h5py.File) -> None:
        pc = self.cfg.probes
        fh.attrs.update(dim=self.dim, interval=pc.interval, start=pc.start, volume_diameter=pc.volume_diameter,
                        volume_height=pc.volume_height, lowpass_hz=pc.lowpass_hz,
                        surface_threshold=pc.surface_threshold, case=self.cfg.name, methods=METHODS)
        fh.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        fh.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        for name, kind in PROBE_KINDS.items():
            n = len(self.positions[name])
            group = fh.create_group(name)
            group.create_dataset("position", data=self.positions[name])
            for value in kind.value_names(self.dim):
                group.create_dataset(value, shape=(0, n), maxshape=(None, None), dtype="f8", chunks=(256, max(1, n)))
        label_layout(fh, self.cfg.to_toml())

    def _add_missing_kinds(self, path: Path) -> None:
        """A continued file written before a kind was declared gets that kind's group (the rows
        so far NaN), so that every declared dataset exists (on a copy, renamed into place)."""
        with h5py.File(path, "r") as fh:
            missing = [name for name in PROBE_KINDS if name not in fh]
        if not missing:
            return
        with io._replacing(path) as tmp:
            shutil.copyfile(path, tmp)
            with _open_for_append(tmp) as fh:
                m = fh["time"].shape[0]
                for name in missing:
                    n = len(self.positions[name])
                    group = fh.create_group(name)
                    group.create_dataset("position", data=self.positions[name])
                    for value in PROBE_KINDS[name].value_names(self.dim):
                        group.create_dataset(value, data=np.full((m, n), np.nan), maxshape=(None, None),
                                             dtype="f8", chunks=(256, max(1, n)))
                label_layout(fh, groups=missing)

    # -- checkpoints --------------------------------------------------------------------
    def _filtered(self) -> list[int]:
        """Core indices of the probes whose kind keeps a filter state (a checkpoint stores theirs)."""
        out, first = [], 0
        for name, _, n, _ in self._blocks:
            if PROBE_KINDS[name].filter_state:
                out += list(range(first, first + n))
            first += n
        return out

    def state(self) -> dict:
        """The probes' carried-over state for a checkpoint (pending samples are stored first):
        next_k, next_time, and the low-pass memory fstate (n, 4) and fstarted (n,) of the n
        probes whose kind filters (the wave probes). probes.h5 is synced to the disk first: the
        checkpoint's samples survive a power cut as the checkpoint does."""
        self.flush()
        if self._unsynced and self._path is not None and self._broken is None:
            with open(self._path, "rb") as raw:
                os.fsync(raw.fileno())
            self._unsynced = False
        full = self._core.probes_state(self.n_probes)
        rows = self._filtered()
        return {"next_k": full["next_k"], "next_time": full["next_time"],
                "fstate": full["fstate"][rows].reshape(-1, 4), "fstarted": full["fstarted"][rows]}

    def restore_state(self, state: dict, step: int) -> None:
        """Continues the probes of a checkpoint taken at ``step``: the schedule and the filters
        go on where they stood, and the next :meth:`open` keeps the file's rows up to ``step``."""
        rows = self._filtered()
        fstate = np.asarray(state["fstate"], dtype=float).reshape(-1, 4)
        fstarted = np.asarray(state["fstarted"]).ravel()
        if len(fstate) != len(rows) or len(fstarted) != len(rows):
            raise ValueError(f"the checkpoint's probe state holds {len(fstate)} filter states, the case's probes "
                             f"need {len(rows)}: the case's [probes] changed since the checkpoint")
        full_state = np.zeros((self.n_probes, 4))
        full_started = np.zeros(self.n_probes, dtype=np.int32)
        full_state[rows], full_started[rows] = fstate, fstarted
        self._core.set_probes_state(state["next_k"], full_state, full_started)
        self._memory = []
        self._continue_step = int(step)

    def close(self) -> None:
        """Stores the pending samples and ends the file (its twin removed)."""
        try:
            self.release()
        finally:
            self._path = None

    def release(self) -> None:
        """Stores the pending samples and removes the twin (the end of a run() call: the folder
        then holds probes.h5 alone; the next append makes the twin again)."""
        try:
            if self._path is not None and self._broken is None:
                self.flush()
        finally:
            self._drop_shadow()

    def _drop_shadow(self) -> None:
        if self._path is not None:
            for p in (shadow_path(self._path), _swap_path(self._path)):
                try:
                    p.unlink(missing_ok=True)
                except OSError:
                    pass
        self._shadow_ready, self._behind = False, []

    # -- samples ------------------------------------------------------------------------
    def _columns(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """The sample rows split into the datasets "<kind>/<value>" (m, n probes of the kind)."""
        m = values.shape[0]
        out = {}
        for name, col, n, nv in self._blocks:
            block = values[:, col:col + n * nv].reshape(m, n, nv)
            for j, value in enumerate(PROBE_KINDS[name].value_names(self.dim)):
                out[f"{name}/{value}"] = block[:, :, j]
        return out

    def flush(self) -> int:
        """Takes the core's pending samples and stores them; returns how many."""
        taken = self._core.probes_take(self._n_cols)
        m = len(taken["time"])
        if m == 0:
            return 0
        if self.discard:
            return m
        chunk = {"time": taken["time"], "step": taken["step"], **self._columns(taken["values"])}
        if self._path is None:
            self._memory.append(chunk)
        else:
            self._append(chunk)
        return m

    def _append(self, chunk: dict) -> None:
        """Appends samples: to the twin (which first gets the rows of the previous flush, that it
        lacks), closed, then swapped with probes.h5 by renames (os.link, os.replace), so that
        probes.h5 is never a file being written. A write that fails (disk full) leaves probes.h5
        as its last flush had it and is an OSError naming it. The room for the rows is checked
        first (io.check_room). A write that fails inside HDF5 keeps its broken handle, never
        closed or flushed again: HDF5 can crash the process when it closes a file whose writes
        failed (the twin is removed all the same)."""
        if self._broken is not None:
            raise self._broken
        path, shadow = self._path, shadow_path(self._path)
        try:
            if not self._shadow_ready:   # (a plain copy: a full disk fails it outside HDF5)
                _swap_path(path).unlink(missing_ok=True)
                shutil.copyfile(path, shadow)
                self._shadow_ready, self._behind = True, []
            rows = _concat(self._behind + [chunk])
            n0, m = self._rows - sum(len(c["time"]) for c in self._behind), len(rows["time"])
            io.check_room(path, self._room(n0, m), current=os.path.getsize(shadow), margin=APPEND_MARGIN)
        except OSError as exc:
            self._fail(exc)
            raise self._broken from None
        fh, held = None, []
        try:
            fh = _open_for_append(shadow)
            _append_rows(fh, rows, n0, held)
            fh.close()
        except (RuntimeError, OSError) as exc:
            if fh is not None:   # (with its datasets: HDF5 would fail, loudly, to close them too)
                _BROKEN_FILES.append((fh, held))
            self._fail(exc)
            raise self._broken from None
        try:
            self._swap(path, shadow, chunk)
        except OSError as exc:
            self._fail(exc)
            raise self._broken from None
        self._rows += len(chunk["time"])
        self._unsynced = True

    def _swap(self, path: Path, shadow: Path, chunk: dict) -> None:
        """The twin (with the new rows) becomes probes.h5, the old probes.h5 the twin (behind by
        ``chunk``). At every instant probes.h5 names a complete file: the old one, then the new."""
        swap = _swap_path(path)
        swap.unlink(missing_ok=True)
        try:
            os.link(path, swap)    # (the old file keeps a name while the new one replaces it)
        except OSError:            # no hard links on this file system: a fresh copy for the twin
            os.replace(shadow, path)
            self._shadow_ready, self._behind = False, []
            return
        os.replace(shadow, path)
        os.replace(swap, shadow)
        self._behind = [chunk]

    def _fail(self, exc: BaseException) -> None:
        """Records a failed write (the OSError names probes.h5) and removes the twin."""
        err = io.write_error(exc, self._path)
        if not err.filename or Path(err.filename).name != self._path.name:
            err = OSError(err.errno, err.strerror, str(self._path))
        self._broken = err
        self._drop_shadow()

    def _room(self, n0: int, m: int) -> int:
        """Bytes an append of m rows to a file of n0 rows adds: HDF5 allocates whole chunks, at the
        end of the file, for the rows that cross into new ones (metadata: APPEND_MARGIN)."""
        return sum((-(-(n0 + m) // rows) - -(-n0 // rows)) * nbytes for rows, nbytes in self._chunk_bytes)

    def data(self) -> "ProbeData":
        """Everything sampled so far (from memory, or from probes.h5 once the recorder writes one)."""
        self.flush()
        if self._path is not None:
            with _open_for_reading(self._path) as fh:
                return _read(fh)
        pc = self.cfg.probes
        chunks = self._memory
        groups = {}
        for name, kind in PROBE_KINDS.items():
            n = len(self.positions[name])
            groups[name] = ProbeGroup(self.positions[name], {
                v: (np.concatenate([c[f"{name}/{v}"] for c in chunks]) if chunks else np.zeros((0, n)))
                for v in kind.value_names(self.dim)})
        return ProbeData(
            dim=self.dim, time=np.concatenate([c["time"] for c in chunks]) if chunks else np.zeros(0),
            step=np.concatenate([c["step"] for c in chunks]) if chunks else np.zeros(0, int), groups=groups,
            attrs={"interval": pc.interval, "lowpass_hz": pc.lowpass_hz, "volume_diameter": pc.volume_diameter,
                   "volume_height": pc.volume_height, "surface_threshold": pc.surface_threshold,
                   "methods": METHODS})


@dataclass
class ProbeGroup:
    """The probes of one kind: their positions and, per declared value, the samples."""

    position: np.ndarray                            # (n, coordinates)
    values: dict = field(default_factory=dict)      # value name -> (m, n)

    def between(self, keep: np.ndarray) -> "ProbeGroup":
        return ProbeGroup(self.position, {k: v[keep] for k, v in self.values.items()})


@dataclass
class ProbeData:
    """The samples of a run's probes (arrays: rows = samples), one :class:`ProbeGroup` per probe
    kind (``data["pressure"].values["p"]``); the velocity and wave probes also as attributes."""

    dim: int
    time: np.ndarray
    step: np.ndarray
    groups: dict = field(default_factory=dict)      # kind name -> ProbeGroup
    attrs: dict = field(default_factory=dict)

    @classmethod
    def from_arrays(cls, dim, time, step, velocity_position, wave_position, velocity, coverage, eta, eta_lowpass,
                    attrs=None) -> "ProbeData":
        """Velocity and wave samples given as arrays (synthetic data, tests); no other kinds."""
        groups = {"velocity": ProbeGroup(np.asarray(velocity_position), {**velocity, "coverage": coverage}),
                  "wave": ProbeGroup(np.asarray(wave_position), {"eta": eta, "eta_lowpass": eta_lowpass})}
        return cls(dim, np.asarray(time), np.asarray(step), groups, dict(attrs or {}))

    def __getitem__(self, kind: str) -> ProbeGroup:
        if kind not in self.groups:
            raise KeyError(f"no {kind!r} probes in this record: it has {', '.join(self.groups) or 'none'}")
        return self.groups[kind]

    # the velocity and wave probes, as the analysis reads them
    @property
    def velocity_position(self) -> np.ndarray:
        return self["velocity"].position

    @property
    def wave_position(self) -> np.ndarray:
        return self["wave"].position

    @property
    def velocity(self) -> dict:
        return {k: v for k, v in self["velocity"].values.items() if k in VELOCITY_NAMES[self.dim]}

    @property
    def coverage(self) -> np.ndarray:
        return self["velocity"].values["coverage"]

    @property
    def eta(self) -> np.ndarray:
        return self["wave"].values["eta"]

    @property
    def eta_lowpass(self) -> np.ndarray:
        return self["wave"].values["eta_lowpass"]

    def since(self, t_from: float) -> "ProbeData":
        """The samples from time t_from on."""
        return self.between(t_from, np.inf)

    def between(self, t_from: float, t_to: float) -> "ProbeData":
        """The samples with t_from <= time < t_to."""
        keep = (self.time >= t_from - 1e-12) & (self.time < t_to - 1e-12)
        return ProbeData(self.dim, self.time[keep], self.step[keep],
                         {k: g.between(keep) for k, g in self.groups.items()}, dict(self.attrs))

    def table(self) -> pd.DataFrame:
        """One row per probe and value of every kind: position, time mean, standard deviation
        and the number of finite samples (NaN: outside the fluid), units from the declarations."""
        rows = []
        for name, group in self.groups.items():
            kind = PROBE_KINDS.get(name)
            units = {v.name: v.units for v in kind.values(self.dim)} if kind else {}
            for value, series in group.values.items():
                for k in range(group.position.shape[0]):
                    x = series[:, k]
                    finite = x[np.isfinite(x)]
                    rows.append({"kind": name, "probe": k,
                                 "position": ", ".join(f"{c:.4g}" for c in group.position[k]),
                                 "value": value, "units": units.get(value, ""),
                                 "mean": float(np.mean(finite)) if finite.size else np.nan,
                                 "std": float(np.std(finite)) if finite.size else np.nan,
                                 "samples": int(finite.size)})
        return pd.DataFrame(rows, columns=["kind", "probe", "position", "value", "units", "mean", "std", "samples"])


# probe files whose writes failed: kept open until the process ends (see ProbeRecorder._append)
_BROKEN_FILES: list = []
#: the room beyond its rows and chunks an append must leave (B-tree nodes, object headers)
APPEND_MARGIN = 64 * 1024


def shadow_path(path: str | Path) -> Path:
    """The hidden twin of a probe file that the appends write (RUN/.probes.h5.shadow.tmp): a
    temporary file, removed at the end of every run and by a resume (checkpoint.clean_after)."""
    path = Path(path)
    return path.parent / f".{path.name}.shadow.tmp"


def _swap_path(path: Path) -> Path:
    return path.parent / f".{path.name}.swap.tmp"


def _open_for_append(path: Path) -> h5py.File:
    """A probe file (the twin, a private copy) opened for appending, in the outputs' format range,
    without HDF5's file lock: a reader that still holds the inode since it was probes.h5 must not
    stop the run."""
    try:
        return h5py.File(path, "r+", libver=io.LIBVER, locking=False)
    except (TypeError, ValueError):   # (an HDF5 without the locking switch)
        return h5py.File(path, "r+", libver=io.LIBVER)


def _open_for_reading(path: Path) -> h5py.File:
    """A probe file opened for reading; one written in SWMR mode by an older version and left
    flagged open-for-write by a killed writer opens in SWMR mode."""
    try:
        return h5py.File(path, "r")
    except OSError:
        return h5py.File(path, "r", libver=io.SWMR_LIBVER, swmr=True)


def _concat(chunks: list[dict]) -> dict:
    if len(chunks) == 1:
        return chunks[0]
    return {key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]}


def _append_rows(fh: h5py.File, rows: dict, n0: int, held: list) -> None:
    """Writes ``rows`` (one array per dataset, and the times to every group's time coordinate)
    after the first n0 rows of an open probe file (HDF5's low-level calls: the high-level ones
    cost a few times more per dataset). The datasets opened go to ``held``, so that a caller
    can keep them from being closed after a failed write."""
    m = len(rows["time"])
    targets = list(rows.items()) + [(f"{name}/time", rows["time"]) for name in PROBE_KINDS if name in fh]
    for key, values in targets:
        ds = h5py.h5d.open(fh.id, key.encode())
        held.append(ds)
        shape = (n0 + m,) + tuple(ds.shape[1:])
        ds.set_extent(shape)
        data = np.ascontiguousarray(values, dtype=ds.dtype)
        if data.shape != (m,) + shape[1:]:
            raise ValueError(f"probes {key}: {data.shape} rows for a dataset of {shape}")
        if data.size == 0:
            continue
        space = ds.get_space()
        space.select_hyperslab((n0,) + (0,) * (len(shape) - 1), data.shape)
        memory = h5py.h5s.create_simple(data.shape)
        held += [space, memory]
        ds.write(memory, space, data)


def truncate_after(path: str | Path, step: int) -> int:
    """Keeps the samples of ``path`` taken at steps <= ``step`` (the rule checkpoint.clean_after
    applies to snapshots) and returns how many were removed. The file is rewritten on a
    temporary file and renamed into place (also when nothing is removed), in the present format:
    that also repairs a file of an older version whose SWMR writer was killed, which HDF5 would
    refuse to open for writing again. Rows left half-appended (some datasets longer than others;
    an older version's kill) are dropped."""
    path = Path(path)
    io.check_not_truncated(path, "probe")
    with _open_for_reading(path) as src:
        rows = [name for name, ds in _datasets(src) if ds.maxshape[0] is None]
        m = min(src[name].shape[0] for name in rows)
        keep = int(np.searchsorted(src["step"][:m], int(step), side="right"))   # steps increase
        with io.atomic_h5(path, size_hint=path.stat().st_size + 256 * 1024) as dst:
            dst.attrs.update(dict(src.attrs))
            for name, ds in _datasets(src):
                if name in rows:
                    dst.create_dataset(name, data=ds[:keep], dtype=ds.dtype, maxshape=ds.maxshape, chunks=ds.chunks)
                elif not ds.is_scale:   # positions: as ProbeRecorder created them
                    dst.create_dataset(name, data=ds[()])
            label_layout(dst)
        n_before = src["time"].shape[0]
    return n_before - keep


def _labels(dim: int) -> dict[str, tuple[str, str]]:
    out = {"time": ("s", "sample time (the first step at or after the scheduled time)"),
           "step": ("1", "time step of the sample")}
    for name, kind in PROBE_KINDS.items():
        where = "horizontal position (columns: axis; no z)" if kind.horizontal else "position (columns: axis)"
        out[f"{name}/position"] = ("m", f"{name} probe {where}")
        out[f"{name}/time"] = out["time"]
        for axis in io.AXIS_NAMES[dim][:kind.coords(dim)]:
            out[f"{name}/{axis}"] = ("m", f"{name} probe position, {axis}")
        for v in kind.values(dim):
            out[f"{name}/{v.name}"] = (v.units, v.long_name)
    return out


def label_layout(fh: h5py.File, case_toml: str = "", groups: list[str] | None = None) -> None:
    """Units, long names, dimension scales (time; time, probe and axis in each group) and CF
    coordinates of a probe file whose datasets exist; a group without its own time coordinate
    or its per-axis coordinates (a file from before them) gets them here."""
    if case_toml or "case_toml" not in fh.attrs:
        io.stamp(fh, case_toml)
    fh.attrs["Conventions"] = io.CONVENTIONS   # (also on a continued file stamped before it)
    dim = int(fh.attrs["dim"])
    time = fh["time"]
    if groups is None:
        time.make_scale("time")
        io.attach(fh["step"], time)
    for group, kind in PROBE_KINDS.items():
        if group not in fh or (groups is not None and group not in groups):   # (a file from before the kind)
            continue
        axes = io.AXIS_NAMES[dim][:kind.coords(dim)]
        g = fh[group]
        position = g["position"]
        if "time" not in g:
            g.create_dataset("time", data=time[()], maxshape=(None,), dtype="f8", chunks=(1024,))
        g["time"].make_scale("time")
        probe = io.make_scale(g, "probe", np.arange(position.shape[0], dtype=np.int64),
                              long_name=f"{group} probe index")
        axis = io.make_scale(g, "axis", np.array(axes, dtype=h5py.string_dtype()), long_name="coordinate axis")
        io.attach(position, probe, axis)
        for k, name in enumerate(axes):
            if name not in g:
                g.create_dataset(name, data=position[:, k])
            io.attach(g[name], probe)
        # xarray's rule for coordinates that no variable lists (CF allows only subsets of a
        # variable's dimensions there): the (probe, axis) position becomes a coordinate too
        g.attrs["coordinates"] = "position"
        for name, ds in g.items():
            if name not in ("position", "probe", "axis", "time") + axes:
                io.attach(ds, g["time"], probe)
                ds.attrs["coordinates"] = " ".join(axes)
    for name, (units, long_name) in _labels(dim).items():
        if name in fh:
            io.label(fh[name], units, long_name)


def _datasets(fh: h5py.File) -> list[tuple[str, h5py.Dataset]]:
    out = []
    fh.visititems(lambda name, obj: out.append((name, obj)) if isinstance(obj, h5py.Dataset) else None)
    return out


def probes_path(run: str | Path) -> Path:
    """RUN/probes.h5 for a run folder, or the path itself for a file."""
    run = Path(run)
    return run / FILE_NAME if run.is_dir() else run


def read_probes(run: str | Path) -> ProbeData:
    """The probe samples of a run folder or of a probes.h5 file (also while the run writes it,
    or after it stopped)."""
    path = probes_path(run)
    if not path.is_file():
        raise FileNotFoundError(f"no probe file {path}: the case defines no [probes], or the run has not started")
    io.check_not_truncated(path, "probe")
    try:
        fh = _open_for_reading(path)
    except OSError as exc:
        raise ValueError(f"{path} cannot be read as a probe file (HDF5: {exc})") from None
    with fh:
        return _read(fh)


def _read(fh: h5py.File) -> ProbeData:
    dim = int(fh.attrs["dim"])
    present = [name for name in PROBE_KINDS if name in fh]
    rows = [fh["time"]] + [fh[f"{name}/{v}"] for name in present for v in PROBE_KINDS[name].value_names(dim)]
    m = min(ds.shape[0] for ds in rows)   # (a kill may have left some datasets a row longer)
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in fh.attrs.items()}
    groups = {}
    for name, kind in PROBE_KINDS.items():
        if name in present:
            groups[name] = ProbeGroup(fh[f"{name}/position"][()],
                                      {v: fh[f"{name}/{v}"][:m] for v in kind.value_names(dim)})
        else:   # a file from before the kind existed: no probes of it
            groups[name] = ProbeGroup(np.zeros((0, kind.coords(dim))),
                                      {v: np.zeros((m, 0)) for v in kind.value_names(dim)})
    return ProbeData(dim=dim, time=fh["time"][:m], step=fh["step"][:m], groups=groups, attrs=attrs)
