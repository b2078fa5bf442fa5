"""The options added for upstream compatibility (Verlet, MLS filter, tensile correction,
the sphysics-2.2 profile): thread independence, conservation, configuration errors.
Agreement with upstream itself is tested in tests/regression."""
from __future__ import annotations

import subprocess
import sys
import os

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.case import load_case
from sphysics_rough.model.profiles import profile_options

SCRIPT = r"""
import sys, numpy as np, sphysics_rough as sr
from sphysics_rough.case import load_case
out = {}
for name, over in (("verlet", {"time.integrator": "verlet", "time.verlet_euler_every": 7}),
                   ("mls", {"time.mls_every": 5}),
                   ("cubic_tensile", {"physics.kernel": "cubic", "physics.profile": "sphysics-2.2"}),
                   ("profile_sps", {"physics.viscosity": "sps", "physics.profile": "sphysics-2.2"})):
    cfg = load_case("dambreak", quick=True, overrides=over)
    sim = sr.Simulation(cfg)
    sim.run(until=0.02, output_every=0.02, progress=False)
    for k, v in sim.state().items():
        out[f"{name}_{k}"] = v
np.savez(sys.argv[1], **out)
"""


def test_new_options_bitwise_identical_with_one_and_two_threads(tmp_path):
    res = []
    for n in (1, 2):
        env = dict(os.environ, OMP_NUM_THREADS=str(n))
        subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / f"t{n}.npz")], env=env, check=True, timeout=600)
        res.append(np.load(tmp_path / f"t{n}.npz"))
    assert res[0].files
    for k in res[0].files:
        assert np.array_equal(res[0][k], res[1][k]), k


def _run(overrides, until=0.05):
    cfg = load_case("still_water", quick=True, overrides=overrides)
    sim = sr.Simulation(cfg, threads=1)
    sim.run(until=until, output_every=until, progress=False)
    return sim


def test_verlet_keeps_still_water_still():
    """Hydrostatic tank: the Verlet scheme (Euler step every 40) stays at rest and conserves mass."""
    sim = _run({"time.integrator": "verlet"})
    d = sim.diagnostics().iloc[-1]
    assert d["max_speed"] < 0.05
    assert d["mass"] == pytest.approx(sim.diagnostics().iloc[0]["mass"], rel=1e-14)


def test_mls_filter_keeps_hydrostatic_density():
    """First-order MLS reproduces a linear density field: applied at every step of the still
    tank it leaves the hydrostatic density as the unfiltered run does (measured rms change
    0.035 against 0.033 kg/m3 after 29 steps), while the zeroth-order Shepard filter pulls
    the densities next to the free surface and the walls down (0.22 kg/m3)."""
    base = load_case("still_water", quick=True)
    s0 = sr.Simulation(base, threads=1).state()
    fluid = s0["kind"] == 0

    def rms_change(overrides):
        st = _run(overrides, until=0.01).state()
        return float(np.sqrt(np.mean((st["rho"][fluid] - s0["rho"][fluid]) ** 2)))

    none = rms_change({"time.shepard_every": 0})
    mls = rms_change({"time.mls_every": 1, "time.shepard_every": 0})
    shepard = rms_change({"time.shepard_every": 1})
    assert mls < 1.25 * none
    assert shepard > 4 * mls


def test_one_density_filter_only():
    with pytest.raises(ValueError, match="time.mls_every"):
        load_case("still_water", quick=True, overrides={"time.mls_every": 10, "time.shepard_every": 10})


def test_unknown_profile_is_named():
    with pytest.raises(ValueError, match="physics.profile"):
        load_case("still_water", quick=True, overrides={"physics.profile": "sphysics-1.0"})


def test_profile_table():
    cfg = load_case("dambreak", quick=True, overrides={"physics.profile": "sphysics-2.2", "physics.kernel": "cubic"})
    opts = profile_options(cfg)
    assert opts["tensile_dp_ratio"] == pytest.approx(2 / 3)
    assert opts["kernel_upstream_constants"] == 1 and opts["wall_no_slip"] == 0
    assert profile_options(load_case("dambreak", quick=True)) == {}
