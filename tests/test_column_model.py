"""tools/column_model.py: the 1D closure against exact solutions."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import column_model  # noqa: E402

from sphysics_rough.model.cases import load_case  # noqa: E402


def test_laminar_open_channel_is_the_half_parabola():
    # no eddy viscosity, no drag: u = (g S / nu) (H z - z^2 / 2), H the depth from the floor
    cfg = load_case("condition8", overrides={"physics.sps_blend": 0.0, "physics.sps_cs": 0.0,
                                             "bed.drag_cd": 0.0, "physics.nu0": 1e-2})
    prof = column_model.solve(cfg, cells=400)
    g_s = 9.81 * np.sin(np.arctan(cfg.physics.slope))
    top = cfg.surface
    exact = g_s / 1e-2 * (top * prof.z - 0.5 * prof.z**2)
    assert np.allclose(prof.u, exact, rtol=2e-3, atol=1e-4 * exact.max())


def test_mixing_length_profile_balances_the_driving_stress():
    # steady state: the total stress at every height equals g S times the fluid above it minus
    # the drag below the surface; at the datum (no drag above the crest) (nu + l^2|u'|) u' = g S h
    cfg = load_case("condition8")
    prof = column_model.solve(cfg)
    z, u = prof.z.to_numpy(), prof.u.to_numpy()
    dz = z[1] - z[0]
    faces = 0.5 * (z[1:] + z[:-1])
    grad = np.diff(u) / dz
    l = column_model.mixing_length(cfg, faces)
    tau = (cfg.physics.nu0 + l**2 * np.abs(grad)) * grad
    g_s = 9.81 * np.sin(np.arctan(cfg.physics.slope))
    above_crest = faces > cfg.crest + 0.002
    assert np.allclose(tau[above_crest], g_s * (cfg.surface - faces[above_crest]), rtol=2e-3,
                       atol=1e-3 * g_s * cfg.geometry.fill_depth)
    m = column_model.measures(cfg, prof)
    assert m["U"] == pytest.approx(prof.u[(prof.y > 0) & (prof.y <= cfg.geometry.fill_depth)].mean())
