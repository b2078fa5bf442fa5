"""3D: still water, laminar plates periodic in x and y, 2D/3D agreement, the symmetry plane."""
import math

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.case import load_case
from test_still_water import G, bed_pressure


@pytest.fixture(scope="module")
def still3d():
    cfg = load_case("still_water3d")
    sim = sr.Simulation(cfg)
    mass0 = sim.state()["mass"]
    diag = sim.run(until=1.0, output_every=0.1, progress=False)
    return cfg, sim, mass0, diag


def test_still_water_3d_bed_pressure(still3d):
    cfg, sim, _, _ = still3d
    rho_g_h = cfg.physics.rho0 * G * cfg.geometry.fill_depth
    assert bed_pressure(cfg, sim.particles()) == pytest.approx(rho_g_h, rel=0.03)


def test_still_water_3d_at_rest_and_mass_conserved(still3d):
    cfg, sim, mass0, diag = still3d
    df = sim.particles()
    fluid = df[df.kind == 0]
    assert np.sqrt(fluid.u**2 + fluid.v**2 + fluid.w**2).max() < 0.01 * math.sqrt(G * cfg.geometry.fill_depth)
    assert np.array_equal(sim.state()["mass"], mass0)
    assert (diag.n_fluid == diag.n_fluid.iloc[0]).all()


def laminar_profile(cfg, sim):
    df = sim.particles()
    f = df[df.kind == 0]
    dx = cfg.geometry.dx
    rows = np.floor(f.z / dx).astype(int)
    return f, f.groupby(rows).u.mean().to_numpy()


@pytest.fixture(scope="module")
def plates():
    out = {}
    for name in ("poiseuille", "poiseuille3d"):
        cfg = load_case(name)
        sim = sr.Simulation(cfg)
        sim.run(progress=False)
        out[name] = (cfg, sim)
    return out


def test_plates_periodic_in_x_and_y_match_parabola(plates):
    cfg, sim = plates["poiseuille3d"]
    assert list(sim.initial.periodic) == [1, 1, 0]
    f, _ = laminar_profile(cfg, sim)
    gx, nu, depth = cfg.gravity_vector[0], cfg.physics.nu0, cfg.geometry.fill_depth
    umax = gx * depth**2 / (8 * nu)
    exact = gx / (2 * nu) * f.z * (depth - f.z)
    assert np.sqrt(np.mean((f.u - exact) ** 2)) / umax < 0.02
    assert np.abs(f.v).max() < 1e-6 * umax and np.abs(f.w).max() < 1e-2 * umax


def test_2d_and_3d_laminar_profiles_agree_within_1_percent(plates):
    cfg2, sim2 = plates["poiseuille"]
    cfg3, sim3 = plates["poiseuille3d"]
    assert cfg2.h == pytest.approx(cfg3.h, rel=1e-12) and cfg2.geometry.dx == cfg3.geometry.dx
    _, p2 = laminar_profile(cfg2, sim2)
    _, p3 = laminar_profile(cfg3, sim3)
    assert np.max(np.abs(p2 - p3)) < 0.01 * np.max(p2)


def duct(symmetry_y: bool) -> sr.CaseConfig:
    return sr.CaseConfig.from_dict({
        "name": "duct", "dim": 3,
        "geometry": {"type": "periodic_channel", "dx": 0.005, "length": 0.05, "width": 0.06,
                     "fill_depth": 0.04, "top_wall": True, "symmetry_y": symmetry_y},
        "physics": {"h_coefficient": 0.8981462390204986, "viscosity": "laminar", "nu0": 1e-3,
                    "gravity": [1e-2, 0.0, 0.0], "c0": 0.2},
        "time": {"variable_dt": True, "dt": 1e-3, "end_time": 2.0, "output_every": 1.0},
    })


def test_half_width_with_symmetry_plane_matches_full_width():
    profiles = {}
    for sym in (False, True):
        sim = sr.Simulation(duct(sym))
        if sym:
            assert sim.initial.symmetry_axis == 2 and sim.initial.pos[:, 1].max() < 0.03
        sim.run(progress=False)
        df = sim.particles()
        f = df[df.kind == 0]
        cells = [np.floor(f.y / 0.005).astype(int), np.floor(f.z / 0.005).astype(int)]
        profiles[sym] = f.groupby(cells).u.mean()
    full, half = profiles[False], profiles[True]
    assert len(half) == len(full) // 2
    diff = (full.loc[half.index] - half).abs().max()
    assert diff < 0.01 * full.max()
    assert full.max() > 1e-3    # the duct flow developed


def test_symmetry_plane_reflects_crossing_particles():
    sim = sr.Simulation(duct(True))
    fluid = np.flatnonzero(sim.view("kind") == 0)
    pos, vel = sim.view("pos"), sim.view("vel")
    k = fluid[np.argmax(pos[1, fluid])]          # the fluid particle nearest the plane
    vel[1, k] = 2.0                               # heading through it
    sim.run(until=sim.time + 3 * sim.dt, progress=False)
    assert sim.view("pos")[1].max() <= 0.03      # nobody ends on the far side of the plane


def test_side_walls_limit_the_mixing_length_in_3d():
    """The modified SPS's mixing length is at most kappa x the distance to the nearer side wall:
    from the same state, nu_t is smaller next to the wall and unchanged in the middle."""
    from sphysics_rough.case import load_case
    nu_t = {}
    for walls in (False, True):
        cfg = load_case("condition8", dim=3, overrides={
            "geometry.dx": 0.02, "geometry.length": 0.2, "probes.velocity": [], "probes.wave": [],
            "physics.sps_side_walls": walls})
        sim = sr.Simulation(cfg, threads=1)
        for _ in range(3):   # the eddy viscosity follows the strain rate of the evaluation before
            sim.evaluate_rates()
        y, kind = sim.view("pos")[1].copy(), sim.view("kind").copy()
        nu_t[walls] = sim.view("nu_t").copy()
    fluid = kind == 0
    near, far = fluid & (y < 0.03), fluid & (y > 0.05)
    assert near.any() and far.any()
    assert np.all(nu_t[True][near] <= nu_t[False][near]) and (nu_t[True][near] < nu_t[False][near]).any()
    assert np.array_equal(nu_t[True][far], nu_t[False][far])


def test_momentum_budget_takes_the_drag_the_core_applied():
    """force_drag is the drag the core applied (bed and side walls), summed over the fluid:
    with only the side-wall drag on, it is negative, and it equals sum(m a_drag) / (A rho0) with
    a_drag = -0.5 C_D |u| u / thickness inside the wall layer."""
    from sphysics_rough.case import load_case
    cfg = load_case("condition8", dim=3, overrides={
        "geometry.dx": 0.02, "geometry.length": 0.2, "probes.velocity": [], "probes.wave": [],
        "bed.drag_cd": 0.0, "bed.wall_drag_cd": 2.0})
    sim = sr.Simulation(cfg, threads=1)
    sim.advance(1e30, 1)
    sim.evaluate_rates()         # the rates of the present state, which the check below recomputes
    row = sim.record_diagnostics()
    pos, vel, kind, m = (sim.view(k).copy() for k in ("pos", "vel", "kind", "mass"))
    fluid = kind == 0
    thickness = cfg.geometry.dx            # bed.wall_drag_thickness = 0: one particle spacing
    inside = fluid & (pos[1] < thickness)
    speed = np.sqrt((vel ** 2).sum(axis=0))
    expect = -(0.5 * 2.0 / thickness * speed * vel[0] * m)[inside].sum()
    area = cfg.geometry.length * 0.5 * cfg.geometry.width
    assert inside.any() and row["force_drag"] < 0
    assert row["force_drag"] == pytest.approx(expect / (area * cfg.physics.rho0), rel=1e-12)
