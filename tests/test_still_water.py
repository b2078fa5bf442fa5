"""2D still-water tank (about 2000 fluid particles): hydrostatic after 1 s."""
import math

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.instruments.interpolate import shepard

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


def bed_pressure(cfg, df):
    """Pressure probes one smoothing length above the bed (Shepard interpolation of the fluid,
    complete there), across the middle half of the tank, extrapolated hydrostatically to z = 0."""
    h, length = cfg.h, cfg.geometry.length
    xs = np.linspace(0.25 * length, 0.75 * length, 9)
    if cfg.dim == 2:
        pts = np.column_stack([xs, np.full(len(xs), h)])
    else:
        ys = np.linspace(0.25 * cfg.geometry.width, 0.75 * cfg.geometry.width, 5)
        pts = np.array([[x, y, h] for x in xs for y in ys])
    return shepard(df, pts, "p", h, cfg.physics.kernel).mean() + cfg.physics.rho0 * G * h


def test_bed_pressure_is_hydrostatic(settled):
    cfg, _, _, df, _ = settled
    rho_g_h = cfg.physics.rho0 * G * cfg.geometry.fill_depth
    assert bed_pressure(cfg, df) == pytest.approx(rho_g_h, rel=0.03)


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
