"""Particle-by-particle agreement with upstream over 1 to 1000 steps of the dam break.

* A_fp64 (upstream with every real promoted to float64) against this float64 code:
  round-off only, positions to 1e-10 m after 1 and 10 steps and 1e-8 m after 100 (issue 3;
  measured here: 2.5e-16, 1.8e-15 and 5.6e-15 m).
* A, B, C, E, F, G, A15 (float32 upstream): within the envelope of upstream's own
  single-versus-double difference, max and rms |dr| of A against A_fp64 at the same step
  (reference README: max 4.9e-6 / 1.0e-5 m, rms 1.1e-6 / 2.0e-6 m after 100 / 1000 steps),
  computed here from the two reference runs. That envelope is one sample of float32 rounding
  noise, and this code matches A_fp64 to 1e-14 m, so A itself lands on the envelope; the
  tolerance is the envelope plus 10 % (ENVELOPE_MARGIN), the same for every configuration.
* F (Verlet): upstream's float32 position update x + xdot dt + a dt^2/2 drops the
  dt^2/2 a term (4.9e-8 m for a falling particle) wherever half an ulp of x exceeds it
  (x >= 1 m), a systematic lag of the falling column. Compared plainly, F leaves the A
  envelope (4.8e-5 m after 1000 steps, expected failure below); with that one rounding
  emulated in the test harness it lies far inside it (8e-7 m).
* E (symplectic): positions inside the envelope, velocities and densities above it
  (100 steps: 4.7e-5 m/s, 2.1e-3 kg/m3 against 3.9e-5, 1.3e-3), from upstream's float32
  density update rho0 (2 - eps dt)/(2 + eps dt); with that rounding emulated, 1.8e-5 m/s and
  9.2e-4 kg/m3 (test below).
* Filter, boundary-update and Euler steps: the first step of each (B, G step 30; A15 step
  15; F steps 40, 41) moves densities by up to 0.5-5.6 kg/m3 upstream; here they must agree
  to the density envelope of step 100 (1.2e-3 kg/m3, reference README).
"""
from __future__ import annotations

import numpy as np
import pytest

from sphysics_rough.legacy.compare import particle_differences
from upstream_runs import ref_snapshot, runner

pytestmark = pytest.mark.regression
ENVELOPE_MARGIN = 1.10
FP64_TOL = {1: 1e-10, 10: 1e-10, 100: 1e-8}     # m, issue 3
DENSITY_ENVELOPE_100 = 1.2e-3                    # kg/m3, reference README (A vs A_fp64, step 100)


def envelope(step: int) -> dict[str, float]:
    """Upstream's single-vs-double difference (A against A_fp64), fluid particles."""
    nb = runner("A").nb
    return particle_differences(ref_snapshot("A_fp64", step), ref_snapshot("A", step), nb)


@pytest.mark.parametrize("step", [1, 10, 100])
def test_fp64_positions_to_round_off(step):
    r = runner("A_fp64")
    d = particle_differences(r.state(step), ref_snapshot("A_fp64", step), r.nb)
    assert d["dr_max"] < FP64_TOL[step], d


@pytest.mark.long
def test_fp64_1000_steps_stay_at_round_off():
    # no tolerance in issue 3 beyond 100 steps; 1e-8 m as at 100 (measured 1e-14 m)
    r = runner("A_fp64")
    d = particle_differences(r.state(1000), ref_snapshot("A_fp64", 1000), r.nb)
    assert d["dr_max"] < 1e-8, d


def _check_envelope(cfg: str, step: int) -> dict:
    r = runner(cfg, float32_verlet_positions=cfg == "F")
    d = particle_differences(r.state(step), ref_snapshot(cfg, step), r.nb)
    env = envelope(step)
    assert d["dr_max"] <= ENVELOPE_MARGIN * env["dr_max"], (cfg, step, d, env)
    assert d["dr_rms"] <= ENVELOPE_MARGIN * env["dr_rms"], (cfg, step, d, env)
    return d


@pytest.mark.parametrize("cfg", ["A", "B", "C", "E", "F", "G", "A15"])
def test_100_steps_within_float32_envelope(cfg):
    _check_envelope(cfg, 100)


def test_A_1000_steps_within_float32_envelope():
    _check_envelope("A", 1000)


@pytest.mark.long
@pytest.mark.parametrize("cfg", ["B", "C", "E", "F", "G", "A15"])
def test_1000_steps_within_float32_envelope(cfg):
    _check_envelope(cfg, 1000)


@pytest.mark.xfail(strict=True, reason="Verlet (F) without emulating upstream's float32 position update: "
                   "rms |dr| 1.46e-6 m after 100 steps (envelope 1.09e-6), max 4.8e-5 m after 1000 "
                   "(docs/upstream-differences.md)")
def test_verlet_plain_float64_positions_leave_envelope():
    r = runner("F")
    d = particle_differences(r.state(100), ref_snapshot("F", 100), r.nb)
    env = envelope(100)
    assert d["dr_max"] <= ENVELOPE_MARGIN * env["dr_max"] and d["dr_rms"] <= ENVELOPE_MARGIN * env["dr_rms"]


def test_symplectic_float32_density_explains_E():
    r = runner("E", float32_symplectic_density=True)
    d = particle_differences(r.state(100), ref_snapshot("E", 100), r.nb)
    env = envelope(100)
    assert d["dv_max"] <= ENVELOPE_MARGIN * env["dv_max"], (d, env)
    assert d["drho_max"] <= ENVELOPE_MARGIN * env["drho_max"], (d, env)
    assert d["dr_max"] <= ENVELOPE_MARGIN * env["dr_max"], (d, env)


@pytest.mark.parametrize("cfg, step", [("B", 30), ("G", 30), ("A15", 15), ("F", 40), ("F", 41)])
def test_filter_boundary_and_euler_steps(cfg, step):
    """Shepard (B) and MLS (G) filter at step 30, the first boundary density update of A15
    (step 15), the first Verlet Euler step (F, step 40) and the leap-frog step after it."""
    r = runner(cfg)
    d = particle_differences(r.state(step), ref_snapshot(cfg, step), 0)   # boundaries included
    assert d["drho_max"] < DENSITY_ENVELOPE_100, d
    assert d["dr_max"] < envelope(100)["dr_max"], d
