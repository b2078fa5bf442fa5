"""Warm starts (flow.warm_start): a developed state of a case's particles, made from a run's
checkpoint (tools/make_warm_start.py), checked against the case's geometry, and the packaged
library (warmstarts/), every state of which must load into its case."""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.case import load_case
from sphysics_rough.model import geometry, warmstart

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("make_warm_start", ROOT / "tools" / "make_warm_start.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def developed(tmp_path_factory):
    """A short quick condition-8 run (its checkpoint) and the warm start made from it."""
    base = tmp_path_factory.mktemp("ws")
    cfg = load_case("condition8", quick=True)
    sim = sr.Simulation(cfg, threads=1)
    sim.run(until=0.2, output_every=0.1, output_dir=base / "run", progress=False)
    path = _tool().make(base / "run", base / "state.h5", "a test state", "pytest")
    return cfg, sim, path


def test_a_warm_start_holds_the_runs_state_in_particle_order(developed):
    cfg, sim, path = developed
    state = sim.state()                       # copies in particle order
    with h5py.File(path, "r") as fh:
        for name in ("pos", "vel", "rho", "mass"):
            np.testing.assert_array_equal(fh[name][()], state[name])
        attrs = dict(fh.attrs)
    assert attrs["time"] == pytest.approx(sim.time)
    assert attrs["case"] == "condition8" and attrs["dim"] == 2 and attrs["dx"] == cfg.geometry.dx
    assert "[geometry]" in attrs["case_toml"] and attrs["made_by"] == "pytest"
    assert attrs["version"] == sr.__version__


def test_a_run_from_a_warm_start_begins_in_its_state(developed):
    cfg, sim, path = developed
    warm = sr.Simulation(cfg.with_overrides({"flow.warm_start": str(path)}), threads=1)
    assert warm.time == 0.0
    state, start = sim.state(), warm.state()
    for name in ("pos", "vel", "rho", "mass", "kind"):
        np.testing.assert_array_equal(start[name], state[name])
    # not the lattice: the developed flow moved the particles
    lattice = geometry.generate(cfg)
    assert not np.array_equal(lattice.pos, start["pos"])
    # an ensemble member of a warm start: the member's noise on the warm state's velocities
    member = sr.Simulation(cfg.with_overrides({"flow.warm_start": str(path), "flow.realisation": 3}), threads=1)
    dv = member.state()["vel"] - state["vel"]
    fluid = state["kind"] == geometry.FLUID
    assert 0 < np.abs(dv[fluid]).max() <= 1e-9 and np.all(dv[~fluid] == 0)


def test_a_warm_start_of_other_particles_is_refused(developed):
    cfg, _, path = developed
    other = cfg.with_overrides({"geometry.dx": 0.02, "flow.warm_start": str(path)})
    with pytest.raises(ValueError, match="another geometry"):
        sr.Simulation(other)


def test_auto_takes_the_library_state_where_there_is_one_and_else_the_lattice():
    from sphysics_rough.model import warmstart as ws
    cfg = load_case("condition8")                         # the condition cases' default: 'auto'
    assert ws.resolve(cfg.flow.warm_start, cfg.name, cfg.dim, cfg.geometry.dx).name == "condition8_2d_dx5mm.h5"
    coarse = cfg.with_overrides({"geometry.dx": 0.01})    # no state at this dx: the lattice, said so
    assert ws.resolve(coarse.flow.warm_start, coarse.name, coarse.dim, coarse.geometry.dx) is None
    assert "starting from the lattice" in ws.describe(coarse)
    np.testing.assert_array_equal(geometry.generate(coarse).pos,
                                  geometry.generate(coarse.with_overrides({"flow.warm_start": ""})).pos)
    # 'library' is strict
    with pytest.raises(ValueError, match="the library has no state 'condition8_2d_dx10mm'"):
        geometry.generate(coarse.with_overrides({"flow.warm_start": "library"}))


def test_the_library_names_what_it_lacks_and_bad_files_are_named(tmp_path, monkeypatch):
    cfg = load_case("condition8", quick=True).with_overrides({"flow.warm_start": "library"})
    with pytest.raises(ValueError, match=r"flow.warm_start = 'library': the library has no state "
                                         r"'condition8_2d_dx10mm'"):
        sr.Simulation(cfg)
    with pytest.raises(ValueError, match="neither 'library', 'auto', '' nor an existing warm-start file"):
        sr.Simulation(cfg.with_overrides({"flow.warm_start": str(tmp_path / "missing.h5")}))
    bogus = tmp_path / "bogus.h5"
    with h5py.File(bogus, "w") as fh:
        fh["x"] = 1
    with pytest.raises(ValueError, match="is not a warm-start file"):
        sr.Simulation(cfg.with_overrides({"flow.warm_start": str(bogus)}))


def test_the_command_line_starts_from_a_warm_start_and_records_it(developed, tmp_path):
    _, _, path = developed
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "sphysics_rough.case", "condition8", "--quick", "--until", "0.3",
                          "--output-every", "0.1", "--no-progress", "--warm-start", str(path), "--out", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "warm start: state.h5 (a test state" in res.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["warm_start"]["description"] == "a test state"
    assert "warm_start = " in (out / "case.toml").read_text()


@pytest.mark.parametrize("entry", warmstart.library_entries(), ids=lambda e: e["key"])
def test_every_packaged_warm_start_loads_into_its_case(entry):
    # the library's states must match what the geometry generator builds today
    cfg = load_case(entry["case"], dim=int(entry["dim"])).with_overrides(
        {"geometry.dx": float(entry["dx"]), "flow.warm_start": "library"})
    ps = geometry.generate(cfg)
    assert ps.n > 0 and np.isfinite(ps.pos).all() and np.isfinite(ps.vel).all()
    fluid = ps.kind == geometry.FLUID
    assert np.abs(ps.vel[fluid, 0]).mean() > 0.1     # a developed flow, not a state at rest
    for key in ("case_toml", "time", "version", "commit", "made_by", "description"):
        assert key in entry, key


def test_the_runner_prints_the_ensemble_of_exactly_its_configuration(monkeypatch):
    import pandas as pd
    from sphysics_rough import case
    from sphysics_rough.instruments import reference
    from sphysics_rough.studies.sweep import config_hash
    cfg = load_case("condition8")
    assert cfg.flow.warm_start == "auto"
    # the ensemble ran with the library's state: 'auto' that finds it is the same configuration
    row = {"case": "condition8", "config_hash": config_hash(cfg.with_overrides({"flow.warm_start": "library"})),
           "until": 20.0, "members": 4, "u_mean": 0.431,
           "u_sd": 0.002, "u_error_mean": 0.0023, "u_error_sd": 0.0047, "doc": "docs/conditions.md"}
    monkeypatch.setattr(reference, "model_ensembles", lambda: pd.DataFrame([row]))
    line = case.ensemble_line(cfg, 20.0001)
    assert "4 round-off members" in line and "U = 0.4310 +- 0.0020 m/s (+0.2 % +- 0.5 %" in line
    # another member of the same configuration is the same ensemble; another setting or length is not
    assert case.ensemble_line(cfg.with_overrides({"flow.realisation": 2}), 20.0) == line
    assert case.ensemble_line(cfg.with_overrides({"bed.drag_cd": 0.5}), 20.0) == ""
    assert case.ensemble_line(cfg, 10.0) == ""


def test_the_packaged_ensemble_table_is_one_the_runner_reads():
    from sphysics_rough.instruments import reference
    table = reference.model_ensembles()
    assert {"case", "config_hash", "until", "members", "u_mean", "u_sd", "u_error_mean", "u_error_sd"} <= set(table)
    assert (table.members >= 2).all() and (table.u_sd >= 0).all()


def test_the_packaged_ensemble_table_holds_the_main_jobs_configuration():
    """README promises that the main job (condition 8, its defaults) prints its model ensemble:
    the packaged data/model_ensembles.csv must hold that configuration (rerun
    tools/conditions_ensembles.py --ensemble-table after changing a condition default)."""
    from sphysics_rough import case
    cfg = load_case("condition8")
    line = case.ensemble_line(cfg, cfg.time.end_time)
    assert "round-off members" in line and "of Table 3.1" in line
