"""The f90wrap binding: zero-copy float64 views, writes seen by Fortran, errors as exceptions."""
import subprocess
import sys

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough.core._binding import CoreSolver


@pytest.fixture
def sim(cases_dir):
    cfg = sr.CaseConfig.from_toml(cases_dir / "still_water.toml").quick_variant()
    return sr.Simulation(cfg)


def test_views_are_float64_zero_copy(sim):
    for name in ("pos", "vel", "rho", "mass", "press", "acc"):
        v = sim.view(name)
        assert v.dtype == np.float64
        assert v.flags["F_CONTIGUOUS"]
        assert not v.flags["OWNDATA"]
    assert sim.view("pos").shape == (2, sim.n_particles)
    assert sim.view("kind").dtype == np.int32
    # the same memory every time: a write through one view shows in another
    a, b = sim.view("rho"), sim.view("rho")
    a[0] = 1234.5
    assert b[0] == 1234.5


def test_python_writes_are_seen_by_fortran(sim):
    fluid = sim.view("kind") == 0
    vel = sim.view("vel")
    vel[0, fluid] = 2.0            # u = 2 m/s on every fluid particle, through the view
    d = sim._core.diagnostics()    # kinetic energy and momentum summed in Fortran
    mass = sim.view("mass")[fluid].sum()
    assert d["kinetic_energy"] == pytest.approx(0.5 * mass * 4.0, rel=1e-12)
    assert d["momentum_x"] == pytest.approx(2.0 * mass, rel=1e-12)


def test_fortran_updates_are_seen_through_views_held_before(cases_dir):
    sim = sr.Simulation(sr.CaseConfig.from_toml(cases_dir / "dambreak.toml").quick_variant())
    vel = sim.view("vel")
    assert np.all(vel == 0.0)
    sim.run(until=sim.time + 5 * sim.dt, progress=False)
    assert sim.step >= 5
    assert np.max(np.abs(vel)) > 1e-3   # the view held before the run follows the Fortran state


def test_invalid_arguments_raise_and_interpreter_survives():
    core = CoreSolver()
    with pytest.raises(sr.ConfigError, match="dim"):
        core.resize(5, 10)
    with pytest.raises(sr.ConfigError, match="particle count"):
        core.resize(2, -3)
    with pytest.raises(ValueError, match="not set up|dx"):
        core.setup()
    with pytest.raises(ValueError, match="threads"):
        sr.set_num_threads(0)
    # still alive and usable
    core.resize(2, 4)
    assert core.view("pos").shape == (2, 4)


def test_fortran_side_validation_names_the_option(sim):
    sim._core.options.cfl = 5.0
    with pytest.raises(ValueError, match="cfl"):
        sim._core.setup()
    sim._core.options.cfl = 0.2
    sim._core.options.kernel = 7
    with pytest.raises(ValueError, match="kernel"):
        sim._core.setup()


def test_thread_count_is_settable():
    sr.set_num_threads(1)
    assert sr.max_threads() == 1
    sr.set_num_threads(2)
    assert sr.max_threads() == 2


def test_error_stop_is_unreachable_from_python():
    # a run with a bad particle must raise, never kill the interpreter: check in a subprocess
    code = (
        "import sphysics_rough as sr\n"
        "from sphysics_rough.core._binding import CoreSolver\n"
        "c = CoreSolver(); c.resize(2, 3)\n"
        "try:\n    c.setup()\nexcept ValueError as e:\n    print('raised', e)\n"
        "print('alive')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "raised" in out.stdout and "alive" in out.stdout
