"""The Python API of a run folder: sphysics_rough.load_case and sphysics_rough.Run(folder), which
reads the run's own case.toml and gives the profile, probes and diagnostics as DataFrames (xarray)
with units, the vertical named z as in the files."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import sphysics_rough as sr
from sphysics_rough.core import io
from sphysics_rough.instruments import uniform_flow


@pytest.fixture(scope="module")
def c8_api_run(tmp_path_factory):
    """condition 8, quick, 0.8 s through the API (probes on, a snapshot every 0.1 s)."""
    out = tmp_path_factory.mktemp("api") / "run"
    cfg = sr.load_case("condition8", quick=True, overrides={"time.output_every": 0.1})
    sim = sr.Simulation(cfg)
    sim.run(until=0.8, output_dir=out, progress=False)
    return out, cfg


def test_load_case_and_run_are_top_level_names():
    for name in ("load_case", "Run", "Simulation", "read_snapshot", "read_diagnostics", "read_probes"):
        assert name in sr.__all__ and callable(getattr(sr, name)), name
    assert sr.load_case("still_water").name == "still_water"


def test_run_reads_its_own_case(c8_api_run):
    out, cfg = c8_api_run
    run = sr.Run(out)
    assert run.config.to_toml() == cfg.to_toml()
    assert "condition8" in repr(run) and len(run.snapshots()) == len(run.times()) >= 8


def test_profile_names_the_vertical_z_with_units(c8_api_run):
    out, cfg = c8_api_run
    prof = sr.Run(out).profile()
    assert list(prof.columns[:5]) == ["z", "height", "u", "u_rms", "w_rms"]
    assert prof.attrs["units"]["z"] == "m" and prof.attrs["units"]["u"] == "m s-1"
    assert prof.attrs["t_from"] == pytest.approx(0.4, abs=1e-3) and prof.attrs["t_to"] == pytest.approx(0.8, abs=1e-3)
    assert np.allclose(prof.z - prof.height, cfg.datum)
    # the same numbers as the function the report uses, which needs the configuration again
    ref = uniform_flow.mean_velocity_profile(out, cfg, t_from=prof.attrs["t_from"])
    assert np.allclose(prof.u, ref.u) and np.allclose(prof.height, ref.y)
    # z is the files' coordinate: the layers lie within the fluid of the snapshots
    last = io.read_snapshot(io.list_snapshots(out).path.iloc[-1])
    fluid = last[last.kind == 0]
    assert fluid.z.min() - cfg.geometry.dx <= prof.z.min() and prof.z.max() <= fluid.z.max() + cfg.geometry.dx
    # a window of its own
    window = sr.Run(out).profile(t_from=0.2, t_to=0.5)
    assert window.attrs["t_from"] == 0.2 and window.attrs["t_to"] == 0.5


def test_diagnostics_and_probes_come_with_units(c8_api_run):
    out, _ = c8_api_run
    run = sr.Run(out)
    diag = run.diagnostics()
    assert isinstance(diag, pd.DataFrame) and diag.time.iloc[-1] == pytest.approx(0.8, abs=1e-3)
    assert diag.attrs["units"]["time"] == "s"
    data = run.probes()
    assert data["velocity"].values["u"].shape[1] == 20 and data.time[-1] <= 0.81
    table = run.probe_table()
    assert set(table.kind) >= {"velocity", "wave"} and (table[table.value == "u"].units == "m s-1").all()
    pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    ds = run.probe_dataset("velocity")
    assert "time" in ds.coords and ds["u"].attrs["units"] == "m s-1"


def test_bad_inputs_name_the_parameter_and_the_range(c8_api_run, tmp_path):
    out, _ = c8_api_run
    run = sr.Run(out)
    with pytest.raises(sr.ConfigError, match=r"t_from = 5.0 is out of range: must be a time in \[0, 0\.8\d*\] s"):
        run.profile(t_from=5.0)
    with pytest.raises(sr.ConfigError, match=r"t_to = 0.1 is out of range: must be >= t_from"):
        run.profile(t_from=0.3, t_to=0.1)
    n = len(run.snapshots())
    with pytest.raises(sr.ConfigError, match=rf"index = 99 is out of range: must be an integer in \[-{n}, {n - 1}\]"):
        run.snapshot(99)
    with pytest.raises(sr.ConfigError, match="kind = 'speed' is not allowed: must be one of"):
        pytest.importorskip("xarray")
        run.probe_dataset("speed")
    with pytest.raises(FileNotFoundError, match="no case.toml in the folder"):
        sr.Run(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such run folder"):
        sr.Run(tmp_path / "nothing")
    assert run.snapshot(-1).attrs["time"] == pytest.approx(0.8, abs=1e-3)
