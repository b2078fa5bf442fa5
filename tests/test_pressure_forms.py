"""Pressure-term variants (sph_forces, sph_pressure_split): on a disordered particle set the
symmetric term has a zero-order residue proportional to the absolute pressure; the corrected
pair-difference form is exact for a linear pressure field, and the hydrostatic split removes
the hydrostatic part from the pair term."""
import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.model.geometry import ParticleSet

RHO0, C0 = 1000.0, 20.0
B = C0 * C0 * RHO0 / 7.0


def disordered_block(dim, dx=0.01, n_side=12, jitter=0.15, seed=1):
    """A block of fluid particles, positions jittered by jitter*dx, density such that the Tait
    pressure is linear: P = P0 + G . x."""
    rng = np.random.default_rng(seed)
    axes = [np.arange(n_side) * dx + 0.5 * dx] * dim
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    pos += rng.uniform(-jitter, jitter, pos.shape) * dx
    grad = np.array([300.0, -9810.0, 0.0][:dim]) if dim == 2 else np.array([300.0, 150.0, -9810.0])
    press = 2000.0 + pos @ grad
    rho = RHO0 * (1.0 + press / B) ** (1.0 / 7.0)
    n = len(rho)
    ps = ParticleSet(pos=pos, vel=np.zeros_like(pos), rho=rho, mass=np.full(n, RHO0 * dx**dim),
                     kind=np.zeros(n, dtype=np.int32), domain_min=np.full(dim, -1.0),
                     domain_max=np.full(dim, 1.0), periodic=np.zeros(dim, dtype=np.int32))
    return ps, grad


def accelerations(dim, form, ps):
    cfg = sr.CaseConfig.from_dict({
        "name": "block", "dim": dim,
        "geometry": {"type": "box_tank", "dx": 0.01, "length": 0.12, "height": 0.12, "fill_depth": 0.12,
                     **({"width": 0.12} if dim == 3 else {})},
        "physics": {"viscosity": "artificial", "alpha": 0.0, "c0": C0, "pressure_gradient": form,
                    "gravity": [0.0] * dim},
        "time": {"dt": 1e-12, "end_time": 1.0},
    })
    sim = sr.Simulation(cfg, particles=ps, threads=1)
    sim.advance(1.0, 1)     # one step of 1e-12 s: the particles do not move measurably
    acc = np.empty((ps.n, dim))
    acc[sim.view("id")] = sim.view("acc").T     # the core keeps particles sorted by cell
    return acc


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_difference_is_exact_for_a_linear_pressure_field(dim):
    ps, grad = disordered_block(dim, n_side=12 if dim == 2 else 10)
    dx, n_side = 0.01, (12 if dim == 2 else 10)
    # interior: the whole kernel support (2h) inside the block
    h = 0.92 * np.sqrt(dim) * dx
    inner = np.all((ps.pos > 2 * h + 0.5 * dx) & (ps.pos < n_side * dx - 2 * h - 0.5 * dx), axis=1)
    assert inner.sum() >= 4
    exact = -grad[None, :] / ps.rho[:, None]
    err_diff = np.abs(accelerations(dim, "corrected_difference", ps) - exact)[inner].max()
    err_sym = np.abs(accelerations(dim, "symmetric", ps) - exact)[inner].max()
    scale = np.abs(exact).max()
    assert err_diff < 1e-9 * scale
    # the symmetric term's residue on this disordered set is large: the test can tell them apart
    assert err_sym > 1e-2 * scale


def test_hydrostatic_split_is_exact_for_a_hydrostatic_field():
    """Pressure exactly rho0 g (level - z) on a disordered block under gravity: with the split
    the pair term sees zero and the particles feel g (rho0/rho - 1), the exact -grad P/rho + g;
    the plain symmetric term feels its residue."""
    dim, g, level = 2, 9.81, 0.13      # the reference level is the case's still surface
    ps, _ = disordered_block(dim)
    press = RHO0 * g * (level - ps.pos[:, -1])
    ps.rho[:] = RHO0 * (1.0 + press / B) ** (1.0 / 7.0)
    exact = np.zeros((ps.n, dim))
    exact[:, -1] = g * (RHO0 / ps.rho - 1.0)

    def acc(split):
        cfg = sr.CaseConfig.from_dict({
            "name": "block", "dim": dim,
            "geometry": {"type": "box_tank", "dx": 0.01, "length": 0.12, "height": 0.2, "fill_depth": level},
            "physics": {"viscosity": "artificial", "alpha": 0.0, "c0": C0, "pressure_split": split,
                        "gravity": [0.0, -g]},
            "time": {"dt": 1e-12, "end_time": 1.0},
        })
        sim = sr.Simulation(cfg, particles=ps, threads=1)
        sim.advance(1.0, 1)
        out = np.empty((ps.n, dim))
        out[sim.view("id")] = sim.view("acc").T
        return out

    h = 0.92 * np.sqrt(dim) * 0.01
    inner = np.all((ps.pos > 2 * h + 0.005) & (ps.pos < 0.12 - 2 * h - 0.005), axis=1)
    assert np.abs(acc(True) - exact)[inner].max() < 1e-9 * g
    assert np.abs(acc(False) - exact)[inner].max() > 1e-2 * g
