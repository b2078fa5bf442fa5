"""Dam break (quick variant of upstream Case1 geometry): the surge reaches the far wall."""
import numpy as np
import pytest

import sphysics_rough as sr


@pytest.fixture(scope="module")
def run(cases_dir):
    cfg = sr.CaseConfig.from_toml(cases_dir / "dambreak.toml").quick_variant()
    sim = sr.Simulation(cfg)
    n0 = sim.n_particles
    mass0 = sim.state()["mass"]
    diag = sim.run(until=1.0, output_every=0.02, progress=False)
    return cfg, sim, n0, mass0, diag


def test_front_advances_monotonically_and_reaches_far_wall(run):
    cfg, _, _, _, diag = run
    dx, length = cfg.geometry.dx, cfg.geometry.length
    front = diag.fluid_x_max.to_numpy()
    arrived = np.argmax(front >= length - 1.5 * dx)
    assert front[arrived] >= length - 1.5 * dx, f"front only reached {front.max():.3f} m"
    assert np.all(np.diff(front[: arrived + 1]) > 0.0)
    assert diag.time.iloc[arrived] < 1.0


def test_mass_and_particle_count_are_conserved(run):
    _, sim, n0, mass0, diag = run
    assert sim.n_particles == n0 == len(sim.particles())
    assert np.array_equal(sim.state()["mass"], mass0)       # every particle keeps its mass exactly
    # the total, summed in the core's (cell-sorted) order, differs only by summation order
    assert np.allclose(diag["mass"], diag["mass"].iloc[0], rtol=1e-13, atol=0)
    assert (diag.n_fluid == diag.n_fluid.iloc[0]).all()


def test_density_stays_in_window(run):
    _, _, _, _, diag = run
    assert diag.rho_min.min() > 950.0 and diag.rho_max.max() < 1100.0
