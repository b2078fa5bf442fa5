"""Laminar body-force-driven flow between plates (2D Poiseuille, Re ~ 1), periodic in x."""
import numpy as np
import pytest

import sphysics_rough as sr


@pytest.fixture(scope="module")
def run(cases_dir):
    cfg = sr.CaseConfig.from_toml(cases_dir / "poiseuille.toml")
    sim = sr.Simulation(cfg)
    sim.run(until=8.0, output_every=2.0, progress=False)
    earlier = sim.particles()
    sim.run(until=10.0, output_every=2.0, progress=False)
    return cfg, earlier, sim.particles()


def analytic(cfg, z):
    gx, nu, H = cfg.gravity_vector[0], cfg.physics.nu0, cfg.geometry.fill_depth
    return gx / (2 * nu) * z * (H - z), gx * H * H / (8 * nu)


def test_reynolds_number_is_laminar(run):
    cfg, _, _ = run
    _, umax = analytic(cfg, 0.0)
    re = umax * cfg.geometry.fill_depth / cfg.physics.nu0
    assert 1 <= re <= 10


def test_profile_matches_parabola_within_2_percent(run):
    cfg, _, df = run
    fluid = df[df.kind == 0]
    u_exact, umax = analytic(cfg, fluid.z.to_numpy())
    rms = np.sqrt(np.mean((fluid.u.to_numpy() - u_exact) ** 2)) / umax
    assert rms < 0.02


def test_flow_is_steady_and_unidirectional(run):
    cfg, earlier, df = run
    _, umax = analytic(cfg, 0.0)
    fluid, fluid0 = df[df.kind == 0], earlier[earlier.kind == 0]
    assert np.max(np.abs(fluid.u.to_numpy() - fluid0.u.to_numpy())) < 2e-3 * umax
    assert np.max(np.abs(fluid.w)) < 1e-2 * umax


def test_morris_viscosity_gives_the_same_parabola(cases_dir):
    """The Morris et al. (1997) laminar term (physics.viscosity = "laminar_morris", one term file and
    one table row) reaches the analytic profile as Lo & Shao's does: at the nearly uniform density
    of this flow the two forms differ only by O((rho_i - rho_j)^2 / rho^2)."""
    cfg = sr.CaseConfig.from_toml(cases_dir / "poiseuille.toml").with_overrides(
        {"physics.viscosity": "laminar_morris"})
    sim = sr.Simulation(cfg)
    sim.run(until=10.0, output_every=10.0, progress=False)
    fluid = sim.particles().query("kind == 0")
    u_exact, umax = analytic(cfg, fluid.z.to_numpy())
    assert np.sqrt(np.mean((fluid.u.to_numpy() - u_exact) ** 2)) / umax < 0.02
    assert np.max(np.abs(fluid.w)) < 1e-2 * umax
