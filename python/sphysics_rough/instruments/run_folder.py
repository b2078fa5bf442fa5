"""A finished (or running) run folder as Python objects: ``Run(folder)``.

    import sphysics_rough as sr
    run = sr.Run("runs/condition8-quick")
    run.config                 # the CaseConfig of the run's own case.toml
    run.diagnostics()          # DataFrame, one row per output; units in .attrs["units"]
    run.profile()              # the time-averaged velocity profile, z as in the files
    run.probes()               # ProbeData; run.probe_table() a DataFrame; run.probe_dataset("velocity") xarray
    run.snapshot(-1)           # the last snapshot as a DataFrame

It reads what the run wrote, with the run's own configuration (RUN/case.toml, every parameter
resolved), so no case has to be given again; the readers are sphysics_rough.core.io's and
sphysics_rough.core.probes', the profile sphysics_rough.instruments.uniform_flow's.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from .. import extras
from ..core import io, probes as probe_files
from ..core.probes import ProbeData
from ..errors import ConfigError
from ..model.config import CaseConfig
from .uniform_flow import mean_velocity_profile

#: the units of the profile's columns (DataFrame.attrs["units"])
PROFILE_UNITS = {"z": "m", "height": "m", "u": "m s-1", "u_rms": "m s-1", "w_rms": "m s-1", "nu_t": "m2 s-1",
                 "samples": "1"}


class Run:
    """A run folder: its configuration, diagnostics, snapshots, velocity profile and probes.

    ``folder`` is a run folder written by ``sphysics-rough run`` or ``Simulation.run(output_dir=...)``
    (it holds case.toml). A folder that is none is a FileNotFoundError naming it and what is missing.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            what = "is a file, not a run folder" if self.folder.exists() else "no such run folder"
            raise FileNotFoundError(f"Run({str(folder)!r}): {what}")
        case = self.folder / "case.toml"
        if not case.is_file():
            raise FileNotFoundError(f"Run({str(folder)!r}): no case.toml in the folder: not a run folder "
                                    f"(a run writes RUN/case.toml when it starts)")
        self.config: CaseConfig = CaseConfig.from_toml(case, resolved=True)

    def __repr__(self) -> str:
        return f"Run({str(self.folder)!r}: {self.config.name}, {self.config.dim}D, {len(self.snapshots())} snapshots)"

    # -- what the run wrote -----------------------------------------------------------------
    def diagnostics(self) -> pd.DataFrame:
        """The diagnostics time series (one row per output: time, step, bulk velocity, energy ...);
        ``.attrs["units"]`` maps each column to its unit, as the file labels it."""
        table = io.read_diagnostics(self.folder)
        units = {}
        with h5py.File(self.folder / "diagnostics.h5", "r") as fh:
            grp = fh["diagnostics"]
            for col in table.columns:
                value = grp[col].attrs.get("units", "") if col in grp else ""
                units[col] = value.decode() if isinstance(value, bytes) else str(value)
        table.attrs["units"] = units
        return table

    def snapshots(self) -> pd.DataFrame:
        """Step, time and path of every snapshot, in time order."""
        return io.list_snapshots(self.folder)

    def snapshot(self, index: int = -1) -> pd.DataFrame:
        """One snapshot as a DataFrame (x, (y,) z, u, (v,) w, rho, p, mass, kind ...; index: particle
        id); ``index`` counts snapshots as a list does (-1: the last)."""
        table = self.snapshots()
        n = len(table)
        if n == 0:
            raise ValueError(f"{self.folder}: the run has written no snapshot yet")
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not -n <= index < n:
            raise ConfigError(f"index = {index!r} is out of range: must be an integer in [{-n}, {n - 1}] "
                              f"(the run has {n} snapshots)")
        return io.read_snapshot(table.path.iloc[int(index)])

    def times(self) -> np.ndarray:
        """The snapshot times [s]."""
        return self.snapshots().time.to_numpy()

    # -- derived ----------------------------------------------------------------------------
    def profile(self, t_from: float | None = None, t_to: float | None = None) -> pd.DataFrame:
        """The time- and reach-averaged velocity profile of the fluid over the snapshots with
        ``t_from <= t <= t_to`` (default: the second half of the run, as the report averages), one
        row per layer of one particle spacing: ``z`` the layer's mean elevation (the files'
        vertical coordinate, m), ``height`` above the bed's zero datum (m), ``u``, ``u_rms``,
        ``w_rms`` (m/s), ``nu_t`` (m2/s, runs with an SPS closure) and ``samples``. In 3D only the
        centreline band counts. ``.attrs`` holds ``units``, ``t_from``, ``t_to`` and ``datum``."""
        times = self.times()
        if not len(times):
            raise ValueError(f"{self.folder}: the run has written no snapshot yet")
        t_last = float(times[-1])
        if t_from is None:
            t_from = 0.5 * t_last
        for name, value in (("t_from", t_from), ("t_to", t_to)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not 0.0 <= value <= t_last):
                raise ConfigError(f"{name} = {value!r} is out of range: must be a time in [0, {t_last:g}] s "
                                  f"(the run's snapshots)")
        if t_to is not None and t_to < t_from:
            raise ConfigError(f"t_to = {t_to!r} is out of range: must be >= t_from = {t_from!r}")
        prof = mean_velocity_profile(self.folder, self.config, t_from=t_from, t_to=t_to)
        datum = self.config.datum
        out = pd.DataFrame({"z": prof.y + datum, "height": prof.y})
        for col in prof.columns:
            if col != "y":
                out[col] = prof[col]
        out.attrs.update(units={c: PROFILE_UNITS[c] for c in out.columns}, t_from=float(t_from),
                         t_to=float(t_last if t_to is None else t_to), datum=float(datum))
        return out

    def probes(self) -> ProbeData:
        """The probe samples (sphysics_rough.core.probes.ProbeData: ``data["velocity"].values["u"]``,
        ``data.time``); FileNotFoundError where the case defines no probes."""
        return probe_files.read_probes(self.folder)

    def probe_table(self) -> pd.DataFrame:
        """One row per probe and value: position, time mean, standard deviation, samples, units."""
        return self.probes().table()

    def probe_dataset(self, kind: str = "velocity"):
        """One probe kind's group of probes.h5 as a labelled xarray Dataset (coordinates time and
        probe, positions as coordinates, CF units); needs the [xarray] extra."""
        extras.require("xarray", "Run.probe_dataset")
        import xarray as xr
        path = probe_files.probes_path(self.folder)
        if not path.is_file():
            raise FileNotFoundError(f"no probe file {path}: the case defines no [probes]")
        with h5py.File(path, "r") as fh:
            kinds = [k for k in fh if isinstance(fh[k], h5py.Group)]
        if kind not in kinds:
            raise ConfigError(f"kind = {kind!r} is not allowed: must be one of {', '.join(map(repr, kinds))} "
                              f"(the probe groups of {path})")
        with xr.open_dataset(path, engine="h5netcdf", group=kind) as ds:
            return ds.load()


__all__ = ["Run", "PROFILE_UNITS"]
