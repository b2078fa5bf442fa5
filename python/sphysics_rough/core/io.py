"""HDF5 output of a run and readers into pandas.

Layout of a run directory::

    RUN/case.toml                    the configuration that ran
    RUN/snapshots/snap_NNNNNNNN.h5   one file per output (NNNNNNNN = step)
    RUN/diagnostics.h5               the diagnostics time series (table "diagnostics")

Every file is written to a temporary name in the same directory, flushed and renamed:
a reader (or a killed run) only ever sees complete files.

Snapshot file: attributes ``time``, ``step``, ``dim``, ``case`` and the provenance (package
version, commit where known, the resolved case as TOML); datasets ``pos`` (n, dim), ``vel``
(n, dim), ``rho``, ``press``, ``mass``, ``kind`` (0 fluid, 1 boundary), ``particle`` (the id), and where the run
has them ``nu_t`` (SPS eddy viscosity), ``div_r`` and ``free_surface``; rows in the particles'
original order (``id`` = row). The integer fields ``kind`` and ``free_surface`` carry CF
``flag_values`` and ``flag_meanings``.

Every dataset carries ``units`` and ``long_name`` attributes, and the files use HDF5 dimension
scales (``particle`` and ``axis`` in snapshots, ``time`` in diagnostics and probes, ``probe`` in
the probe groups), so that ``xarray.open_dataset(path, engine="h5netcdf")`` gives named dimensions.
Files are created with the user's umask (0644 by default), like any other program's. They are
written in HDF5's format range 1.8-1.10 (:data:`LIBVER`, probes.h5 too; :data:`SWMR_LIBVER`
reads an older version's SWMR probe file), whatever HDF5 h5py bundles, so that the HDF5 1.10 tools (h5dump) and netCDF-4
(ncdump, xarray) read them; the root carries ``Conventions = "CF-1.8"`` (CF with groups).
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from ..model.axes import AXIS_NAMES, VELOCITY_NAMES  # noqa: F401  (the axis convention, declared in the model)
from ..model import core_manifest
from ..version import commit


# units and long names of the snapshot datasets; in 2D mass and energy are per metre of width
_PER_WIDTH = {2: " m-1", 3: ""}
SNAPSHOT_FIELDS = {
    "pos": ("m", "particle position (columns: axis; z is vertical)"),
    "vel": ("m s-1", "particle velocity (columns: axis)"),
    "rho": ("kg m-3", "density"),
    "press": ("Pa", "pressure from the equation of state"),
    "mass": ("kg{w}", "particle mass"),
    "kind": ("1", "particle kind: 0 fluid, 1 boundary"),
    "particle": ("1", "particle id (0-based, the order of the initial state)"),
    "nu_t": ("m2 s-1", "SPS eddy viscosity of the last force evaluation"),
    "div_r": ("1", "divergence of position, sum_j V_j (r_j - r_i) . grad W (dim inside the fluid)"),
    "free_surface": ("1", "free-surface particle: fluid with div_r below probes.surface_threshold"),
}
# CF flags of the integer snapshot fields (value i means the i-th word)
SNAPSHOT_FLAGS = {"kind": "fluid boundary", "free_surface": "not_free_surface free_surface"}
DIAGNOSTIC_UNITS = {
    "time": ("s", "simulated time"), "step": ("1", "time step number"), "dt": ("s", "last time step"),
    # the core's row, from the core manifest
    **{d.name: (d.unit, d.long_name) for d in core_manifest.DIAGNOSTICS},
    # what the package computes from the particles
    "fluid_x_max": ("m", "largest x of the fluid"), "fluid_z_max": ("m", "highest fluid particle"),
    "bulk_u": ("m s-1", "bulk velocity: mean u of the fluid above the datum"),
    "force_gravity": ("m2 s-2", "streamwise gravity force on the fluid per unit bed area and density"),
    "force_drag": ("m2 s-2", "streamwise drag-force term per unit bed area and density"),
    "force_boundary": ("m2 s-2", "streamwise force of the boundary particles per unit bed area and density"),
    "wall_time": ("s", "wall-clock time of the run so far"),
    "particle_steps_per_s": ("s-1", "particle-steps per second of wall time over the last output interval"),
}


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()   # read once: setting it to read it is not thread-safe

# The HDF5 format range of every file written. A newer HDF5 (h5py bundles 2.0) writes formats
# that HDF5 1.10 and netCDF-4 cannot read under libver "latest" (the dimension scales' references
# among them); capping the upper bound at 1.10 keeps the files readable by the field's tools.
LIBVER = ("earliest", "v110")
# SWMR needs superblock version 3, i.e. the lower bound 1.10 too: the probes.h5 of older versions,
# read in SWMR mode when its writer was killed (sphysics_rough.core.probes)
SWMR_LIBVER = ("v110", "v110")
CONVENTIONS = "CF-1.8"   # CF with netCDF-4 groups (probes.h5)


def label(dataset: h5py.Dataset, units: str, long_name: str) -> h5py.Dataset:
    """Sets the CF-style ``units`` and ``long_name`` attributes of a dataset."""
    dataset.attrs["units"] = units
    dataset.attrs["long_name"] = long_name
    return dataset


def make_scale(group: h5py.Group, name: str, data=None, *, units: str = "1", long_name: str = "",
               **create) -> h5py.Dataset:
    """A dataset that is an HDF5 dimension scale named ``name`` (a netCDF dimension for xarray)."""
    ds = group.create_dataset(name, data=data, **create)
    label(ds, units, long_name or name)
    ds.make_scale(name)
    return ds


def attach(dataset: h5py.Dataset, *scales: h5py.Dataset) -> h5py.Dataset:
    """Attaches one dimension scale per axis of ``dataset``."""
    for axis, scale in enumerate(scales):
        dataset.dims[axis].attach_scale(scale)
    return dataset


def stamp(fh: h5py.File, case_toml: str = "") -> None:
    """Provenance in a file's root attributes: package version, commit, the resolved case, and
    the conventions the labels follow."""
    from ..version import __version__
    fh.attrs["Conventions"] = CONVENTIONS
    fh.attrs["sphysics_rough_version"] = __version__
    fh.attrs["commit"] = commit() or "unknown"
    if case_toml:
        fh.attrs["case_toml"] = case_toml


@contextmanager
def _replacing(path: str | Path):
    """A temporary sibling of ``path`` to write; on success it is fsynced and renamed onto
    ``path``, on failure removed: readers only ever see complete files."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)   # mkstemp's 0600 would hide results from colleagues
    try:
        yield tmp
        with open(tmp, "rb+") as raw:
            os.fsync(raw.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


LOCK_NAME = ".lock"
_HELD_LOCKS: set[str] = set()


@contextmanager
def run_lock(run_dir: str | Path):
    """Holds RUN/.lock (an flock, released by the kernel also when the process is killed) while a
    run writes into RUN: a second run into the same folder is refused instead of mixing its files
    with the first one's. Re-entrant within one process."""
    import fcntl
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    key = str(run_dir.resolve())
    if key in _HELD_LOCKS:
        yield
        return
    path = run_dir / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ValueError(f"{run_dir}: cannot take the run folder's lock {path} ({exc.strerror}): the folder must "
                         f"be writable by this user") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        other = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise ValueError(f"{run_dir} is in use by another run (process {other}): wait for it to end, or "
                         f"choose another --out") from None
    except OSError as exc:
        os.close(fd)
        raise ValueError(f"{run_dir}: cannot lock {path} ({exc.strerror})") from None
    try:
        try:
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
        except OSError:
            pass   # (the pid is only for the message of a refused second run)
        _HELD_LOCKS.add(key)
        yield
    finally:
        _HELD_LOCKS.discard(key)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def check_not_truncated(path: str | Path, what: str) -> None:
    """A ValueError when an HDF5 file is shorter than the end-of-file address its superblock
    records (a copy cut short, a disk that filled): an SWMR reader would wait on such a file for
    minutes, retrying the missing metadata. Superblock versions 2 and 3 (libver lower bound 1.8
    or newer: probes.h5); older versions are not checked."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(48)
    if head[:8] != b"\x89HDF\r\n\x1a\n":
        raise ValueError(f"{path}: not an HDF5 file, cannot be read as a {what} file")
    version, size_of_offsets = head[8], head[9]
    if version not in (2, 3) or size_of_offsets not in (4, 8):
        return
    if head[11] & 0x04:   # marked open by an SWMR writer (live, or killed): its EOF may run ahead
        return
    start = 12 + 2 * size_of_offsets   # base address, superblock extension address, then end of file
    eof = int.from_bytes(head[start:start + size_of_offsets], "little")
    size = path.stat().st_size
    if size < eof:
        raise ValueError(f"{path} is truncated ({size} of {eof} bytes): the {what} file cannot be read; "
                         f"restore it from a copy")


def write_error(exc: BaseException, path: str | Path) -> OSError:
    """An HDF5 write failure (h5py raises RuntimeError, with the C errno in its text) as the
    OSError it is: ENOSPC for a full disk, EFBIG past a file-size limit, ..."""
    if isinstance(exc, OSError) and exc.errno:
        return exc
    import errno as errno_codes
    import re
    found = re.search(r"errno = (\d+)", str(exc))
    code = int(found.group(1)) if found else errno_codes.EIO
    return OSError(code, os.strerror(code), str(path))


#: atomic HDF5 files up to this size (the caller's estimate) are built in memory and written by
#: Python: a full disk then fails a plain write, never inside HDF5, whose state after a failed
#: write can crash the process when it closes the file (at exit: a segfault)
IN_MEMORY_BYTES = 256 * 2**20
#: the room a write must leave, beyond its estimate (HDF5 metadata, the free-space manager)
WRITE_MARGIN = 1 << 20


def check_room(path: str | Path, nbytes: int, current: int = 0, margin: int = WRITE_MARGIN) -> None:
    """An OSError (ENOSPC, EFBIG) naming ``path`` when ``nbytes`` more (with ``margin``) do not
    fit on its file system or under the process's file-size limit (RLIMIT_FSIZE; ``current``: the
    file's present size): refused before HDF5 is asked to write."""
    import errno as errno_codes
    import resource
    import shutil
    need = int(nbytes) + int(margin)
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and current + need > limit:
        raise OSError(errno_codes.EFBIG, f"{os.strerror(errno_codes.EFBIG)}: {current + need} bytes would pass "
                                         f"the file-size limit of {limit} (ulimit -f)", str(path))
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free < need:
        raise OSError(errno_codes.ENOSPC, f"{os.strerror(errno_codes.ENOSPC)}: {need} bytes needed, {free} free",
                      str(path))


@contextmanager
def atomic_h5(path: str | Path, size_hint: int | None = None, **h5_kwargs):
    """An h5py.File opened on a temporary sibling of ``path``, renamed onto it on success
    (``h5_kwargs`` go to h5py.File; libver defaults to :data:`LIBVER`). A failed write is an
    OSError (write_error). ``size_hint``: an upper estimate of the file's size; up to
    IN_MEMORY_BYTES the file is built in memory and written by Python, above it checked first
    against the free space and the file-size limit (check_room)."""
    h5_kwargs.setdefault("libver", LIBVER)
    if size_hint is not None and size_hint <= IN_MEMORY_BYTES:
        import io as _stdio
        buffer = _stdio.BytesIO()
        with h5py.File(buffer, "w", **h5_kwargs) as fh:
            yield fh
        atomic_bytes(path, buffer.getbuffer())   # (a full disk: an OSError of this plain write)
        return
    if size_hint is not None:
        check_room(path, size_hint)
    with _replacing(path) as tmp:
        try:
            with h5py.File(tmp, "w", **h5_kwargs) as fh:
                yield fh
        except RuntimeError as exc:
            if "write failed" in str(exc) or "errno" in str(exc):
                raise write_error(exc, path) from None
            raise


def atomic_bytes(path: str | Path, data: bytes) -> None:
    """Writes a file atomically: a temporary sibling, fsync, rename (removed on failure). A failed
    write is an OSError naming ``path`` (a full disk: ENOSPC, past ulimit -f: EFBIG)."""
    try:
        with _replacing(path) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(data)
    except OSError as exc:
        if exc.filename is None and exc.errno:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def atomic_text(path: str | Path, text: str) -> None:
    """Writes a text file atomically."""
    atomic_bytes(path, text.encode("utf-8"))


def _json_clean(value):
    """NaN and infinities as null, numpy scalars and arrays as Python numbers and lists."""
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def json_text(data, indent: int | None = 2, **kwargs) -> str:
    """Strict JSON (RFC 8259: no bare NaN or Infinity, which other JSON readers reject): non-finite
    numbers are written as null."""
    import json
    return json.dumps(_json_clean(data), indent=indent, allow_nan=False, **kwargs) + "\n"


def write_json(path: str | Path, data, indent: int | None = 2) -> None:
    """Strict JSON (see json_text), written atomically."""
    atomic_text(path, json_text(data, indent))


def write_snapshot(path: str | Path, state: dict, *, time: float, step: int, case: str = "",
                   case_toml: str = "") -> None:
    """One snapshot file from a state dictionary (Simulation.state() and, optionally, the
    output fields nu_t, div_r, free_surface), labelled and with dimension scales."""
    n, dim = state["pos"].shape
    raw = sum(np.asarray(v).nbytes for v in state.values())   # (an upper bound: gzip only shrinks it)
    with atomic_h5(path, size_hint=raw + 64 * 1024) as fh:
        fh.attrs["time"] = float(time)
        fh.attrs["step"] = int(step)
        fh.attrs["dim"] = int(dim)
        fh.attrs["case"] = case
        stamp(fh, case_toml)
        particle = make_scale(fh, "particle", np.arange(n, dtype=np.int64), long_name=SNAPSHOT_FIELDS["particle"][1])
        axis = make_scale(fh, "axis", np.array(AXIS_NAMES[dim], dtype=h5py.string_dtype()),
                          long_name="coordinate axis (z vertical)")
        for name in ("pos", "vel", "rho", "press", "mass", "kind", "nu_t", "div_r", "free_surface"):
            if name not in state:
                continue
            ds = fh.create_dataset(name, data=state[name], compression="gzip", compression_opts=1, shuffle=True)
            units, long_name = SNAPSHOT_FIELDS[name]
            label(ds, units.format(w=_PER_WIDTH[dim]), long_name)
            if name in SNAPSHOT_FLAGS:
                meanings = SNAPSHOT_FLAGS[name]
                ds.attrs["flag_values"] = np.arange(len(meanings.split()), dtype=ds.dtype)
                ds.attrs["flag_meanings"] = meanings
            attach(ds, particle, axis) if ds.ndim == 2 else attach(ds, particle)


def write_diagnostics(path: str | Path, table: pd.DataFrame, *, dim: int | None = None,
                      case_toml: str = "") -> None:
    """The diagnostics table as group "diagnostics", one dataset per column over the ``time``
    dimension scale, each labelled (``dim`` decides the per-width units of 2D)."""
    width = _PER_WIDTH.get(dim, "") if dim else ""
    with atomic_h5(path, size_hint=table.memory_usage(deep=True).sum() * 2 + len(case_toml) + 256 * 1024) as fh:
        stamp(fh, case_toml)
        grp = fh.create_group("diagnostics")
        grp.attrs["columns"] = list(table.columns)
        time = None
        if "time" in table:
            time = make_scale(grp, "time", table["time"].to_numpy(), units="s", long_name="simulated time")
        for col in table.columns:
            if col == "time":
                continue
            ds = grp.create_dataset(col, data=table[col].to_numpy())
            units, long_name = DIAGNOSTIC_UNITS.get(col, ("1", col))
            label(ds, units.format(w=width), long_name)
            if time is not None:
                attach(ds, time)


@contextmanager
def _open_h5(path: str | Path, what: str):
    """h5py.File(path, "r") whose failures name the file and what it should be."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what} file")
    try:
        fh = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read as a {what} file (HDF5: {exc})") from None
    with fh:
        yield fh


def read_diagnostics(run_dir: str | Path) -> pd.DataFrame:
    """The diagnostics time series of a run as a DataFrame (one row per output)."""
    path = Path(run_dir) / "diagnostics.h5"
    with _open_h5(path, "diagnostics") as fh:
        if "diagnostics" not in fh or "columns" not in fh["diagnostics"].attrs:
            raise ValueError(f"{path}: not a sphysics_rough diagnostics file (no diagnostics table)")
        grp = fh["diagnostics"]
        cols = [c.decode() if isinstance(c, bytes) else str(c) for c in grp.attrs["columns"]]
        return pd.DataFrame({c: grp[c][()] for c in cols})


def list_snapshots(run_dir: str | Path) -> pd.DataFrame:
    """Step, time and path of every snapshot of a run, in time order (none: an empty table). A
    run folder that does not exist is a FileNotFoundError naming it, not an empty table: a typo
    in the path must not read as a run without snapshots."""
    if not Path(run_dir).is_dir():
        what = "is a file, not a run folder" if Path(run_dir).exists() else "no such run folder"
        raise FileNotFoundError(f"{run_dir}: {what} (list_snapshots reads RUN/snapshots/snap_*.h5)")
    rows = []
    for p in sorted((Path(run_dir) / "snapshots").glob("snap_*.h5")):
        with _open_h5(p, "snapshot") as fh:
            rows.append({"step": int(fh.attrs["step"]), "time": float(fh.attrs["time"]), "path": str(p)})
    return pd.DataFrame(rows, columns=["step", "time", "path"])


def read_snapshot(path: str | Path) -> pd.DataFrame:
    """One snapshot as a DataFrame: x, (y,) z, u, (v,) w, rho, p, mass, kind and, where the run
    wrote them, nu_t, div_r, free_surface; index = particle id. ``df.attrs`` holds time and step.
    A file that is not a snapshot is a ValueError naming it."""
    with _open_h5(path, "snapshot") as fh:
        missing = [k for k in ("pos", "vel", "rho", "press", "mass", "kind") if k not in fh] + \
                  [k for k in ("dim", "time", "step") if k not in fh.attrs]
        if missing:
            raise ValueError(f"{path}: not a sphysics_rough snapshot (no {', '.join(missing)})")
        dim = int(fh.attrs["dim"])
        pos, vel = fh["pos"][()], fh["vel"][()]
        data = {name: pos[:, d] for d, name in enumerate(AXIS_NAMES[dim])}
        data.update({name: vel[:, d] for d, name in enumerate(VELOCITY_NAMES[dim])})
        data["rho"] = fh["rho"][()]
        data["p"] = fh["press"][()]
        data["mass"] = fh["mass"][()]
        data["kind"] = fh["kind"][()]
        for name in ("nu_t", "div_r", "free_surface"):   # in the snapshots of newer runs
            if name in fh:
                data[name] = fh[name][()]
        df = pd.DataFrame(data)
        df.index.name = "id"
        df.attrs["time"] = float(fh.attrs["time"])
        df.attrs["step"] = int(fh.attrs["step"])
    return df


def state_to_frame(state: dict) -> pd.DataFrame:
    """A state dictionary (as from Simulation.state()) as a snapshot-style DataFrame."""
    dim = state["pos"].shape[1]
    data = {name: state["pos"][:, d] for d, name in enumerate(AXIS_NAMES[dim])}
    data.update({name: state["vel"][:, d] for d, name in enumerate(VELOCITY_NAMES[dim])})
    data.update(rho=state["rho"], p=state["press"], mass=state["mass"], kind=state["kind"])
    df = pd.DataFrame(data)
    df.index.name = "id"
    return df


def snapshot_frames(run_dir: str | Path):
    """Iterates over (time, DataFrame) of every snapshot of a run."""
    for row in list_snapshots(run_dir).itertuples():
        yield row.time, read_snapshot(row.path)

