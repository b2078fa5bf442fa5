"""Momentum conservation of the pair terms: a free blob of fluid with random velocities."""
import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.model.geometry import FLUID, ParticleSet


@pytest.mark.parametrize("viscosity", ["artificial", "laminar", "laminar_morris"])
@pytest.mark.parametrize("integrator", ["predictor_corrector", "symplectic"])
def test_free_blob_conserves_momentum(viscosity, integrator):
    dx = 0.01
    cfg = sr.CaseConfig.from_dict({
        "dim": 2,
        "geometry": {"type": "box_tank", "dx": dx, "length": 0.2, "height": 0.2, "fill_depth": 0.1},
        "physics": {"viscosity": viscosity, "nu0": 1e-4, "gravity": [0.0, 0.0], "c0": 5.0},
        "time": {"integrator": integrator, "dt": 1e-4, "end_time": 0.01, "output_every": 0.01},
    })
    rng = np.random.default_rng(7)
    i = np.arange(12)
    x, z = np.meshgrid((i + 0.5) * dx, (i + 0.5) * dx, indexing="ij")
    pos = np.column_stack([x.ravel(), z.ravel()]) + 0.2 * dx * rng.standard_normal((144, 2))
    vel = 0.05 * rng.standard_normal((144, 2))
    n = len(pos)
    ps = ParticleSet(pos=pos, vel=vel, rho=np.full(n, 1000.0), mass=np.full(n, 1000.0 * dx * dx),
                     kind=np.full(n, FLUID, dtype=np.int32), domain_min=np.array([-1.0, -1.0]),
                     domain_max=np.array([1.0, 1.0]), periodic=np.array([0, 0], dtype=np.int32))
    sim = sr.Simulation(cfg, particles=ps)
    p0 = (ps.mass[:, None] * vel).sum(axis=0)
    scale = (ps.mass[:, None] * np.abs(vel)).sum()
    sim.run(until=0.01, output_every=0.01, progress=False)
    s = sim.state()
    p1 = (s["mass"][:, None] * s["vel"]).sum(axis=0)
    assert sim.step == 100
    assert np.max(np.abs(s["vel"] - vel)) > 1e-3          # the pair forces did act
    assert np.all(np.abs(p1 - p0) < 1e-11 * scale)
    assert np.array_equal(s["mass"], ps.mass)
