"""Virtual instruments: the run-time probes of a case (sampled in the Fortran core,
fortran/sph_probes.f90) and their HDF5 file ``RUN/probes.h5``.

The core samples at the end of the first step at or after each scheduled time
``start + k * interval`` and records that step's actual time (the sampling never changes the
time step or the particles: runs with and without probes are bitwise identical). The samples
wait in a core buffer; the run loop takes them after every call into the core and appends them
to ``probes.h5``, which is flushed at once. The file is written in HDF5's single-writer /
multiple-reader (SWMR) mode: it is readable while the run goes on, and a run that stops (error,
kill) leaves every sample flushed before it. Read it with :func:`read_probes`.

Checkpoints (sphysics_rough.checkpoint) carry the probes' own state (:meth:`ProbeRecorder.state`:
the index of the next scheduled sample and each wave probe's low-pass memory), taken after the
pending samples were stored. A resumed run continues ``probes.h5``: the rows after the
checkpoint's step are cut off (:func:`truncate_after`) and the new samples appended, so the
record equals the uninterrupted run's, with no gap and no duplicate. The file is always
(re)built on a temporary file and renamed into place, then opened for appending: a file left
by a killed SWMR writer cannot be opened for writing again (its consistency flags stay set),
and a file still held by another Simulation of the same process cannot be truncated.

Layout of ``probes.h5`` (rows = samples, oldest first)::

    attrs     dim, interval, start, volume_diameter, volume_height, lowpass_hz,
              surface_threshold, case, methods (text)
    time, step                     (m,)
    velocity/position              (n_vel, dim)     sampling-volume centres [m]
    velocity/u, (v,) w             (m, n_vel)       volume-averaged velocity [m/s]
    velocity/coverage              (m, n_vel)       share of the volume inside the fluid
    wave/position                  (n_wave, dim-1)  horizontal positions [m]
    wave/eta                       (m, n_wave)      free-surface elevation z [m]
    wave/eta_lowpass               (m, n_wave)      the same, low-passed (= eta if off)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from . import io
from .config import CaseConfig
from .io import VELOCITY_NAMES

FILE_NAME = "probes.h5"

METHODS = (
    "Velocity: Shepard kernel interpolation of the fluid velocity averaged over the sampling volume "
    "(cylinder, vertical axis; 2D: x-z rectangle) by Gauss quadrature; nodes outside the fluid (colour function < 1/2) are left "
    "out (coverage). Elevation: column method, the highest z where the kernel colour function "
    "sum_j V_j W crosses 1/2, searched down from 2h above the highest free-surface particle "
    "(div r < surface_threshold) within h of the probe; optional causal 2nd-order Butterworth low-pass. "
    "Sample times: the first step at or after each scheduled time (actual time recorded).")


class ProbeRecorder:
    """Defines a case's probes in the core and moves their samples to memory or to probes.h5."""

    def __init__(self, core, cfg: CaseConfig) -> None:
        pc = cfg.probes
        self.cfg = cfg
        self.dim = cfg.dim
        self.velocity = np.array(pc.velocity_points(cfg.dim), dtype=float).reshape(-1, cfg.dim)
        self.wave = np.array(pc.wave_points(cfg.dim), dtype=float).reshape(-1, cfg.dim - 1)
        self._core = core
        core.probes_setup(self.velocity, self.wave, interval=pc.interval, start=pc.start,
                          diameter=pc.volume_diameter, height=pc.volume_height, lowpass_hz=pc.lowpass_hz,
                          surface_threshold=pc.surface_threshold)
        self._fh: h5py.File | None = None
        self._memory: list[dict] = []
        self._continue_step: int | None = None   # set by restore_state: open continues the file
        self._broken: OSError | None = None       # set when a write failed (see _append)
        self._datasets = None                      # (file, {name: dataset}) of the open probe file

    @classmethod
    def for_case(cls, core, cfg: CaseConfig) -> "ProbeRecorder | None":
        return cls(core, cfg) if cfg.probes.defined else None

    # -- file ---------------------------------------------------------------------------
    def open(self, path: str | Path) -> None:
        """Starts the probe file (replacing an earlier one), or, after :meth:`restore_state`,
        continues it from the checkpoint's step; samples taken so far go to it at once."""
        path = Path(path)
        if self._fh is not None and Path(self._fh.filename).resolve() == path.resolve():
            return   # a continued run appends to its file
        self.close()
        if self._continue_step is not None and path.is_file():
            truncate_after(path, self._continue_step)
        else:
            with io.atomic_h5(path, libver="latest") as fh:
                self._create_layout(fh)
        self._continue_step = None
        fh = h5py.File(path, "a", libver="latest")
        fh.swmr_mode = True   # from here on the file stays readable, also after a crash
        self._fh = fh
        for chunk in self._memory:
            self._append(chunk)
        self._memory = []

    def _create_layout(self, fh: h5py.File) -> None:
        pc = self.cfg.probes
        fh.attrs.update(dim=self.dim, interval=pc.interval, start=pc.start, volume_diameter=pc.volume_diameter,
                        volume_height=pc.volume_height, lowpass_hz=pc.lowpass_hz,
                        surface_threshold=pc.surface_threshold, case=self.cfg.name, methods=METHODS)
        n_vel, n_wave = len(self.velocity), len(self.wave)
        fh.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        fh.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        gv = fh.create_group("velocity")
        gv.create_dataset("position", data=self.velocity)
        for name in VELOCITY_NAMES[self.dim] + ("coverage",):
            gv.create_dataset(name, shape=(0, n_vel), maxshape=(None, None), dtype="f8",
                              chunks=(256, max(1, n_vel)))
        gw = fh.create_group("wave")
        gw.create_dataset("position", data=self.wave)
        for name in ("eta", "eta_lowpass"):
            gw.create_dataset(name, shape=(0, n_wave), maxshape=(None, None), dtype="f8",
                              chunks=(256, max(1, n_wave)))
        label_layout(fh, self.cfg.to_toml())

    # -- checkpoints --------------------------------------------------------------------
    def state(self) -> dict:
        """The probes' carried-over state for a checkpoint (pending samples are stored first):
        next_k, next_time, fstate (n_wave, 4), fstarted (n_wave,)."""
        self.flush()
        return self._core.probes_state(len(self.wave))

    def restore_state(self, state: dict, step: int) -> None:
        """Continues the probes of a checkpoint taken at ``step``: the schedule and the filters
        go on where they stood, and the next :meth:`open` keeps the file's rows up to ``step``."""
        self._core.set_probes_state(state["next_k"], state["fstate"], state["fstarted"])
        self._memory = []
        self._continue_step = int(step)

    def close(self) -> None:
        if self._fh is not None and self._broken is None:
            self.flush()
            self._fh.close()
        self._fh = None

    # -- samples ------------------------------------------------------------------------
    def flush(self) -> int:
        """Takes the core's pending samples and stores them; returns how many."""
        chunk = self._core.probes_take(self.dim, len(self.velocity), len(self.wave))
        m = len(chunk["time"])
        if m == 0:
            return 0
        if self._fh is None:
            self._memory.append(chunk)
        else:
            self._append(chunk)
        return m

    def _append(self, chunk: dict) -> None:
        """Appends samples; a write that fails (disk full) leaves the file as its last flush had
        it and is an OSError. The broken handle is kept, never closed or flushed again: HDF5 can
        crash the process when it closes a file whose writes failed."""
        if self._broken is not None:
            raise self._broken
        try:
            self._append_rows(chunk)
        except (RuntimeError, OSError) as exc:
            self._broken = io.write_error(exc, self._fh.filename)
            _BROKEN_FILES.append((self._fh, self._datasets))
            raise self._broken from None

    def _append_rows(self, chunk: dict) -> None:
        fh = self._fh
        m = len(chunk["time"])
        n0 = fh["time"].shape[0]
        columns = {"time": chunk["time"], "step": chunk["step"], "velocity/coverage": chunk["coverage"],
                   "wave/eta": chunk["eta"], "wave/eta_lowpass": chunk["eta_lowpass"]}
        for d, name in enumerate(VELOCITY_NAMES[self.dim]):
            columns[f"velocity/{name}"] = chunk["vel"][:, :, d]
        if self._datasets is None or self._datasets[0] is not fh:   # opened once per file
            self._datasets = (fh, {key: fh[key] for key in columns})
        for key, values in columns.items():
            ds = self._datasets[1][key]
            ds.resize(n0 + m, axis=0)
            ds[n0:n0 + m] = values
        fh.flush()

    def data(self) -> "ProbeData":
        """Everything sampled so far (from memory, or from the file if one is open)."""
        self.flush()
        if self._fh is not None:
            return _read(self._fh)
        pc = self.cfg.probes
        chunks = self._memory
        cat = {k: (np.concatenate([c[k] for c in chunks]) if chunks else None) for k in
               ("time", "step", "vel", "coverage", "eta", "eta_lowpass")}
        m = 0 if cat["time"] is None else len(cat["time"])
        n_vel, n_wave = len(self.velocity), len(self.wave)
        vel = cat["vel"] if m else np.zeros((0, n_vel, self.dim))
        return ProbeData(
            dim=self.dim, time=cat["time"] if m else np.zeros(0), step=cat["step"] if m else np.zeros(0, int),
            velocity_position=self.velocity, wave_position=self.wave,
            velocity={name: vel[:, :, d] for d, name in enumerate(VELOCITY_NAMES[self.dim])},
            coverage=cat["coverage"] if m else np.zeros((0, n_vel)),
            eta=cat["eta"] if m else np.zeros((0, n_wave)),
            eta_lowpass=cat["eta_lowpass"] if m else np.zeros((0, n_wave)),
            attrs={"interval": pc.interval, "lowpass_hz": pc.lowpass_hz, "volume_diameter": pc.volume_diameter,
                   "volume_height": pc.volume_height, "surface_threshold": pc.surface_threshold,
                   "methods": METHODS})


@dataclass
class ProbeData:
    """The samples of a run's probes (arrays: rows = samples)."""

    dim: int
    time: np.ndarray
    step: np.ndarray
    velocity_position: np.ndarray          # (n_vel, dim)
    wave_position: np.ndarray              # (n_wave, dim - 1)
    velocity: dict = field(default_factory=dict)   # "u", ("v",) "w": (m, n_vel)
    coverage: np.ndarray | None = None     # (m, n_vel)
    eta: np.ndarray | None = None          # (m, n_wave)
    eta_lowpass: np.ndarray | None = None  # (m, n_wave)
    attrs: dict = field(default_factory=dict)

    def since(self, t_from: float) -> "ProbeData":
        """The samples from time t_from on."""
        return self.between(t_from, np.inf)

    def between(self, t_from: float, t_to: float) -> "ProbeData":
        """The samples with t_from <= time < t_to."""
        keep = (self.time >= t_from - 1e-12) & (self.time < t_to - 1e-12)
        return ProbeData(self.dim, self.time[keep], self.step[keep], self.velocity_position, self.wave_position,
                         {k: v[keep] for k, v in self.velocity.items()}, self.coverage[keep], self.eta[keep],
                         self.eta_lowpass[keep], dict(self.attrs))


# probe files whose writes failed: kept open until the process ends (see ProbeRecorder._append)
_BROKEN_FILES: list = []


def truncate_after(path: str | Path, step: int) -> int:
    """Keeps the samples of ``path`` taken at steps <= ``step`` (the rule checkpoint.clean_after
    applies to snapshots) and returns how many were removed. The file is rewritten on a
    temporary file and renamed into place (also when nothing is removed): that also repairs a
    file whose writer was killed, which HDF5 would refuse to open for writing again. Rows a
    kill left half-appended (some datasets longer than others) are dropped."""
    path = Path(path)
    io.check_not_truncated(path, "probe")
    with h5py.File(path, "r", libver="latest", swmr=True) as src:
        rows = [name for name, ds in _datasets(src) if ds.maxshape[0] is None]
        m = min(src[name].shape[0] for name in rows)
        keep = int(np.searchsorted(src["step"][:m], int(step), side="right"))   # steps increase
        with io.atomic_h5(path, libver="latest") as dst:
            dst.attrs.update(dict(src.attrs))
            for name, ds in _datasets(src):
                if name in rows:
                    dst.create_dataset(name, data=ds[:keep], dtype=ds.dtype, maxshape=ds.maxshape, chunks=ds.chunks)
                elif not ds.is_scale:   # positions: as ProbeRecorder created them
                    dst.create_dataset(name, data=ds[()])
            label_layout(dst)
        n_before = src["time"].shape[0]
    return n_before - keep


_PROBE_LABELS = {
    "time": ("s", "sample time (the first step at or after the scheduled time)"),
    "step": ("1", "time step of the sample"),
    "velocity/u": ("m s-1", "volume-averaged velocity, x"),
    "velocity/v": ("m s-1", "volume-averaged velocity, y"),
    "velocity/w": ("m s-1", "volume-averaged velocity, z (vertical)"),
    "velocity/coverage": ("1", "share of the sampling volume inside the fluid"),
    "velocity/position": ("m", "probe position (columns: axis)"),
    "wave/eta": ("m", "free-surface elevation z"),
    "wave/eta_lowpass": ("m", "free-surface elevation z, low-passed (lowpass_hz)"),
    "wave/position": ("m", "wave probe position (columns: axis; no z)"),
}


def label_layout(fh: h5py.File, case_toml: str = "") -> None:
    """Units, long names and dimension scales (time; probe and axis in each group) of a probe
    file whose datasets exist; called before the file goes into SWMR mode."""
    if case_toml or "case_toml" not in fh.attrs:
        io.stamp(fh, case_toml)
    dim = int(fh.attrs["dim"])
    for name, (units, long_name) in _PROBE_LABELS.items():
        if name in fh:
            io.label(fh[name], units, long_name)
    time = fh["time"]
    time.make_scale("time")
    io.attach(fh["step"], time)
    for group, axes in (("velocity", io.AXIS_NAMES[dim]), ("wave", io.AXIS_NAMES[dim][:-1])):
        g = fh[group]
        probe = io.make_scale(g, "probe", np.arange(g["position"].shape[0], dtype=np.int64),
                              long_name=f"{group} probe index")
        axis = io.make_scale(g, "axis", np.array(axes, dtype=h5py.string_dtype()), long_name="coordinate axis")
        io.attach(g["position"], probe, axis)
        for name, ds in g.items():
            if name not in ("position", "probe", "axis"):
                io.attach(ds, time, probe)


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
        fh = h5py.File(path, "r", libver="latest", swmr=True)
    except OSError as exc:
        raise ValueError(f"{path} cannot be read as a probe file (HDF5: {exc})") from None
    with fh:
        return _read(fh)


def _read(fh: h5py.File) -> ProbeData:
    dim = int(fh.attrs["dim"])
    m = min(fh["time"].shape[0], fh["wave/eta"].shape[0], fh["velocity/coverage"].shape[0])
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in fh.attrs.items()}
    return ProbeData(
        dim=dim, time=fh["time"][:m], step=fh["step"][:m],
        velocity_position=fh["velocity/position"][()], wave_position=fh["wave/position"][()],
        velocity={name: fh[f"velocity/{name}"][:m] for name in VELOCITY_NAMES[dim]},
        coverage=fh["velocity/coverage"][:m], eta=fh["wave/eta"][:m], eta_lowpass=fh["wave/eta_lowpass"][:m],
        attrs=attrs)
