"""physics.pair_precision = "single": the pair terms in single precision (positions, separations,
per-particle results and the equation of state in double) follow the double-precision loop to
single-precision round-off, on the condition case's full physics in 2D and 3D."""
import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.case import load_case

STEPS = 40


def _state_after(dim, precision):
    # condition 8's own physics (modified SPS in eddy-viscosity form, corrected pressure difference,
    # shifting, delta-SPH, drag, density relaxation; in 3D the preset, 17 680 particles)
    over = {"physics.pair_precision": precision}
    cfg = load_case("condition8", quick=True, dim=dim, overrides=over)
    sim = sr.Simulation(cfg)
    sim.advance(max_steps=STEPS)
    return cfg, sim.state()


@pytest.mark.filterwarnings("ignore:half width")   # the 3D reach's half width rounded to dx
@pytest.mark.parametrize("dim", [2, 3])
def test_single_precision_pair_terms_follow_double(dim):
    cfg, dbl = _state_after(dim, "double")
    _, sgl = _state_after(dim, "single")
    # single precision ran: the states differ, but only at single-precision round-off
    assert not np.array_equal(dbl["vel"], sgl["vel"])
    speed = np.abs(dbl["vel"]).max()
    assert np.abs(sgl["pos"] - dbl["pos"]).max() / cfg.geometry.dx < 1e-4
    assert np.abs(sgl["vel"] - dbl["vel"]).max() / speed < 1e-4
    assert np.abs(sgl["rho"] - dbl["rho"]).max() / cfg.physics.rho0 < 1e-5


def test_pair_precision_is_a_checked_choice():
    with pytest.raises(sr.ConfigError, match="pair_precision") as err:
        load_case("condition8", quick=True, overrides={"physics.pair_precision": "half"})
    assert "double" in str(err.value) and "single" in str(err.value)
