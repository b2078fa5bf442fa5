"""HDF5 outputs (atomic, readable into pandas) and runs that blow up or leave the domain."""
import math

import h5py
import numpy as np
import pandas as pd
import pytest

import sphysics_rough as sr
from sphysics_rough.core import io
from sphysics_rough.case import load_case, main


def test_outputs_are_complete_hdf5_readable_into_pandas(tmp_path):
    cfg = load_case("dambreak", quick=True)
    sim = sr.Simulation(cfg)
    initial = sim.particles()
    sim.run(until=0.03, output_every=0.01, output_dir=tmp_path, progress=False)
    snaps = io.list_snapshots(tmp_path)
    assert list(snaps.step) == sorted(snaps.step) and len(snaps) == 4
    assert snaps.time.iloc[-1] == pytest.approx(0.03, abs=cfg.time.dt)
    first = io.read_snapshot(snaps.path.iloc[0])
    assert isinstance(first, pd.DataFrame)
    assert list(first.columns) == ["x", "z", "u", "w", "rho", "p", "mass", "kind", "div_r", "free_surface"]
    # rows are in original particle order, whatever the core's cell sorting did
    assert np.array_equal(first[["x", "z"]].to_numpy(), initial[["x", "z"]].to_numpy())
    last = io.read_snapshot(snaps.path.iloc[-1])
    assert last.attrs["step"] == sim.step and len(last) == sim.n_particles
    diag = io.read_diagnostics(tmp_path)
    assert len(diag) == 4 and {"time", "step", "mass", "kinetic_energy", "max_speed"} <= set(diag.columns)
    assert not list(tmp_path.rglob("*.tmp"))          # atomic writes leave no temporaries
    assert "dambreak" in (tmp_path / "case.toml").read_text()


def test_density_blow_up_stops_with_named_particle_and_keeps_outputs(tmp_path):
    cfg = load_case("dambreak", quick=True).with_overrides({"time.rho_max_ratio": 1.0005})
    sim = sr.Simulation(cfg)
    with pytest.raises(sr.SimulationError) as err:
        sim.run(until=0.5, output_every=0.005, output_dir=tmp_path, progress=False)
    msg = str(err.value)
    for word in ("step", "t =", "particle", "density", "rho_max_ratio"):
        assert word in msg
    # the error channel: the class names the check, the exception carries where and when
    assert isinstance(err.value, sr.DensityOutOfWindow) and err.value.quantity == "density"
    assert err.value.step == sim.step and err.value.time == pytest.approx(sim.time)
    assert err.value.particle is not None and f"particle {err.value.particle}" in msg
    for p in io.list_snapshots(tmp_path).path:            # every file written is readable
        with h5py.File(p, "r") as fh:
            assert fh["rho"].shape == (sim.n_particles,)
    assert list(tmp_path.glob("snapshots/*_failed.h5"))
    assert len(io.read_diagnostics(tmp_path)) >= 2


def test_particle_leaving_the_domain_is_reported():
    cfg = load_case("still_water", quick=True).with_overrides({"physics.gravity": [0.0, 30.0]})
    sim = sr.Simulation(cfg)
    with pytest.raises(sr.ParticleLeftDomain, match="left the domain.*particle"):
        sim.run(until=1.0, progress=False)


def test_nan_is_detected_within_one_step():
    sim = sr.Simulation(load_case("still_water", quick=True))
    fluid = np.flatnonzero(sim.view("kind") == 0)
    sim.view("vel")[0, fluid[3]] = math.nan
    bad_id = int(sim.view("id")[fluid[3]])
    with pytest.raises(sr.NonFiniteState, match="non-finite") as err:
        sim.run(until=1.0, progress=False)
    assert sim.step == 1 and err.value.step == 1
    assert err.value.particle is not None and err.value.particle <= bad_id   # (the smallest id the NaN reached)


def test_a_core_input_error_is_a_config_error():
    sim = sr.Simulation(load_case("still_water", quick=True))
    with pytest.raises(sr.ConfigError, match="max_steps"):
        sim.advance(max_steps=-1)


def test_cli_lists_and_runs_a_case(tmp_path, capsys):
    assert main(["--list"]) == 0
    listing = capsys.readouterr().out
    assert "dambreak" in listing and "still_water" in listing
    status = main(["still_water", "--quick", "--until", "0.02", "--output-every", "0.01",
                   "--out", str(tmp_path), "--no-progress"])
    assert status == 0
    assert (tmp_path / "snapshot_final.png").stat().st_size > 1000
    assert (tmp_path / "diagnostics.h5").exists()
    assert main(["no_such_case"]) == 2
    again = ["still_water", "--quick", "--until", "0.01", "--out", str(tmp_path), "--no-progress"]
    assert main(again) == 2                      # never mixes with (or silently deletes) an earlier run
    assert main(again + ["--overwrite"]) == 0
    assert len(io.list_snapshots(tmp_path)) == 2  # only the new run's snapshots remain
