"""2D still-water tank (about 2000 fluid particles): hydrostatic after 1 s."""
import math

import numpy as np
import pytest

import sphysics_rough as sr

G = 9.81


@pytest.fixture(scope="module")
def settled(cases_dir):
    cfg = sr.CaseConfig.from_toml(cases_dir / "still_water.toml")
    sim = sr.Simulation(cfg)
    initial = sim.particles()
    diag = sim.run(until=1.0, output_every=0.1, progress=False)
    return cfg, sim, initial, sim.particles(), diag


def test_about_2000_fluid_particles(settled):
    _, sim, *_ = settled
    assert 1800 <= sim.initial.n_fluid <= 2200


def test_bed_pressure_is_hydrostatic(settled):
    cfg, _, _, df, _ = settled
    depth, dx, rho0 = cfg.geometry.fill_depth, cfg.geometry.dx, cfg.physics.rho0
    bottom = df[(df.kind == 0) & (df.z < dx)]          # the row next to the bed
    # extrapolate the row's mean pressure over its height above the bed (z = 0)
    p_bed = bottom.p.mean() + rho0 * G * bottom.z.mean()
    assert p_bed == pytest.approx(rho0 * G * depth, rel=0.03)


def test_water_is_at_rest(settled):
    cfg, _, _, df, diag = settled
    limit = 0.01 * math.sqrt(G * cfg.geometry.fill_depth)
    fluid = df[df.kind == 0]
    assert np.hypot(fluid.u, fluid.w).max() < limit
    assert diag.max_speed.iloc[-1] < limit


def test_mass_and_particles_are_conserved(settled):
    _, _, initial, df, diag = settled
    assert len(df) == len(initial)
    assert np.array_equal(df.mass.to_numpy(), initial.mass.to_numpy())
    assert np.allclose(diag["mass"], diag["mass"].iloc[0], rtol=1e-13, atol=0)
    assert (diag.n_fluid == diag.n_fluid.iloc[0]).all()
    fluid = df[df.kind == 0]
    assert fluid.x.between(0.0, 1.0).all() and (fluid.z > 0.0).all()
