"""Step-1 rates of both force evaluations against upstream (configurations A, B, C; D in
test_periodic_channel.py). Stage 1 acts on upstream's exact initial state (IPART rounded
to float32 as upstream reads it), so it tests the pair loop alone; stage 2 adds the
predictor, artificial viscosity, XSPH, and for C the laminar + SPS terms.

Tolerance 1e-5 of the largest value of each field (issue 3): upstream sums in float32
(relative round-off ~6e-8 per operation over ~50 neighbours), the independent float64
implementation of the algorithm notes (section 20) reached 6-9e-6."""
from __future__ import annotations

import numpy as np
import pytest

from sphysics_rough import legacy
from sphysics_rough.core.simulation import Simulation

from upstream_runs import DATA, reference

pytestmark = pytest.mark.regression
RATE_TOL = 1e-5   # relative to the largest |value| (issue 3, algorithm notes section 20)
# Velocity gradients of stage 2 and the SPS stress built from them are derived from the
# predicted velocities v = dt/2 a^1, where a^1 nearly cancels (pressure against gravity):
# upstream's float32 a^1 carries ~7e-6 of max|a^1| (~3e-3 m/s2), i.e. ~1.5e-7 m/s in v and,
# over a kernel (sum V |grad W| ~ 1/h ~ 26 /m), ~4e-6 1/s in the gradient, ~2e-5 of its
# largest value (measured: dwdz 1.5e-5 along whole rows where w ~ 1e-6). So 2e-5 here.
DERIVED_TOL = 2e-5


def _sim(cfg: str, **core_options) -> tuple[Simulation, int, float]:
    case = legacy.read_case(DATA / cfg)
    opts = {"h": float(case.params["h"]), **core_options}
    sim = Simulation(legacy.case_config(case), threads=1, particles=legacy.particle_set(case), core_options=opts)
    return sim, case.nb, float(case.params["dt"])


def _ordered(sim: Simulation, name: str) -> np.ndarray:
    core = sim._core
    order = np.argsort(core.view("id"), kind="stable")
    a = core.view(name)
    return (a.T[order] if a.ndim == 2 else a[order]).copy()


def stage_rates(cfg: str, **core_options) -> tuple[dict, dict, int]:
    """Our rates of stage 1 (a force evaluation on the initial state) and stage 2 (left in
    the arrays by one full predictor-corrector step), as upstream's fields."""
    sim1, nb, dt = _sim(cfg, **core_options)
    sim1._core.evaluate_rates()
    acc1 = _ordered(sim1, "acc")
    r1 = {"udot": acc1[:, 0], "wdot": acc1[:, 1], "rdot": _ordered(sim1, "drho")}
    sim2, _, _ = _sim(cfg, **core_options)
    sim2._core.advance(1e30, 1)
    acc2, xsph2 = _ordered(sim2, "acc"), _ordered(sim2, "xsph")
    v_half = 0.5 * dt * acc1        # v^0 = 0: the predicted velocity of stage 2
    eps = sim2.config.physics.xsph_eps
    r2 = {"udot": acc2[:, 0], "wdot": acc2[:, 1], "rdot": _ordered(sim2, "drho"),
          "xdot": v_half[:, 0] + eps * xsph2[:, 0], "zdot": v_half[:, 1] + eps * xsph2[:, 1]}
    grad, tau = _ordered(sim2, "vel_grad"), _ordered(sim2, "sps_tau")
    # layout (a + dim (b - 1)): d u_a / d x_b and tau_ab / rho^2 (upstream: tau / rho, kinematic)
    r2.update(dudx=grad[:, 0], dwdx=grad[:, 1], dudz=grad[:, 2], dwdz=grad[:, 3],
              tauxx_over_rho=tau[:, 0], tauxz_over_rho=tau[:, 2], tauzz_over_rho=tau[:, 3])
    return r1, r2, nb


def relative_error(ours: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(ours - ref).max() / np.abs(ref).max())


# boundary particles: only their density rate is used (upstream's udot there is raw, unused)
FIELDS = {1: ("udot", "wdot", "rdot"), 2: ("udot", "wdot", "rdot", "xdot", "zdot")}
FLUID_ONLY = {"udot", "wdot", "xdot", "zdot", "dudx", "dudz", "dwdx", "dwdz",
              "tauxx_over_rho", "tauxz_over_rho", "tauzz_over_rho"}


@pytest.fixture(scope="module", params=["A", "B", "C"])
def rates(request):
    return request.param, stage_rates(request.param)


@pytest.mark.parametrize("stage", [1, 2])
def test_step1_rates_match_upstream(rates, stage):
    cfg, (r1, r2, nb) = rates
    ours = r1 if stage == 1 else r2
    ref = reference(cfg)
    for name in FIELDS[stage]:
        sel = slice(nb, None) if name in FLUID_ONLY else slice(None)
        want = ref[f"r{stage}_{name}"][sel].astype(float)
        if not np.abs(want).max() > 0:
            # stage 1 starts at rest: continuity and XSPH vanish identically
            assert np.abs(ours[name][sel]).max() == 0.0, name
            continue
        err = relative_error(ours[name][sel], want)
        assert err < RATE_TOL, f"{cfg} stage {stage} {name}: relative error {err:.2e}"


def test_sps_stress_and_gradients_match_upstream():
    """C: the velocity gradients of stage 2 and the SPS stress computed from them (used by
    the next evaluation: the one-stage lag), with upstream's filter width and 3D deviator."""
    _, r2, nb = stage_rates("C")
    ref = reference("C")
    for name in ("dudx", "dudz", "dwdx", "dwdz", "tauxx_over_rho", "tauxz_over_rho", "tauzz_over_rho"):
        err = relative_error(r2[name][nb:], ref[f"r2_{name}"][nb:].astype(float))
        assert err < DERIVED_TOL, f"C {name}: relative error {err:.2e}"


def test_truncated_wendland_constants_option():
    """Quirk 1: the profile's truncated Wendland gradient constant 2.7852 scales every
    stage-1 pair force by 2.7852 / (35 / 4 pi) = 1 - 4.06e-6 against the exact constant
    (measured against upstream: 8.1e-6 of max |a| with the exact constant, 6.8e-6 with the
    truncated one, both at float32 round-off level)."""
    exact, _, nb = stage_rates("A", kernel_upstream_constants=0)
    trunc, _, _ = stage_rates("A")
    # pair forces only: remove gravity (the same in both)
    a_exact, a_trunc = exact["wdot"][nb:] + 9.81, trunc["wdot"][nb:] + 9.81
    ratio = float(np.sum(a_trunc * a_exact) / np.sum(a_exact * a_exact))
    assert abs((1.0 - ratio) - (1.0 - 2.7852 / (35.0 / (4.0 * np.pi)))) < 1e-8
