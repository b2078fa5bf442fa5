"""D: the gravity-driven periodic channel (x-periodic, laminar + SPS, g tilted by atan 0.003).

Upstream misses seam neighbour pairs of particles within ~0.1 h of the container end
(quirk 23, algorithm notes section 15: 40 of 991 seam pairs at t = 0, a spurious
+-0.0074 m/s2 on the particles concerned). The sphysics-2.2 profile emulates that cell
layout (seam_upstream = 1) and then reproduces upstream; with the corrected minimum-image
search (seam_upstream = 0, the default profile's behaviour) the difference is confined to
the particles next to the seam."""
from __future__ import annotations

import numpy as np
import pytest

from sphysics_rough import legacy
from sphysics_rough.core.simulation import Simulation
from sphysics_rough.legacy.compare import particle_differences
from upstream_runs import DATA, ref_snapshot, reference, runner

pytestmark = pytest.mark.regression
RATE_TOL = 1e-5          # of the largest |a| (issue 3), as test_rates.py
SEAM_DEFECT = 1e-3       # m/s2: below upstream's 0.0074 m/s2 (per missed pair set), 10x the round-off (1e-4)
PERIOD = 0.5             # m, the container length (reference README)


def _stage1_acc(seam_upstream: int) -> tuple[np.ndarray, int, np.ndarray, float]:
    case = legacy.read_case(DATA / "D")
    opts = {"h": float(case.params["h"]), "seam_upstream": seam_upstream}
    sim = Simulation(legacy.case_config(case), threads=1, particles=legacy.particle_set(case), core_options=opts)
    sim._core.evaluate_rates()
    order = np.argsort(sim._core.view("id"), kind="stable")
    return sim._core.view("acc").T[order].copy(), case.nb, case.particles["x"], float(case.params["h"])


def _seam_distance(x: np.ndarray) -> np.ndarray:
    lo, hi = 0.0025, 0.0025 + PERIOD     # container ends (smallest boundary x, + period)
    return np.minimum(np.abs(x - lo), np.abs(hi - x))


def test_seam_emulated_rates_match_upstream():
    acc, nb, _, _ = _stage1_acc(1)
    ref = reference("D")
    scale = max(np.abs(ref["r1_udot"][nb:]).max(), np.abs(ref["r1_wdot"][nb:]).max())
    for k, name in enumerate(("udot", "wdot")):
        err = np.abs(acc[nb:, k] - ref[f"r1_{name}"][nb:]).max() / scale
        assert err < RATE_TOL, (name, err)


def test_corrected_seam_differs_only_at_the_seam():
    acc_fix, nb, x, h = _stage1_acc(0)
    acc_up, _, _, _ = _stage1_acc(1)
    ref = reference("D")
    du = np.abs(acc_fix[nb:, 0] - ref["r1_udot"][nb:])
    near = _seam_distance(x[nb:]) < 2 * h
    affected = du > SEAM_DEFECT
    assert affected.sum() >= 20                       # upstream's defect is there (34 particles)
    assert np.all(near[affected])                     # and only next to the seam
    # away from the seam both searches give the same pairs, hence the same rates
    assert np.array_equal(acc_fix[nb:][~near], acc_up[nb:][~near])


@pytest.mark.parametrize("step", [1, 10])
def test_corrected_seam_confined_after_steps(step):
    fix, up = runner("D", seam_upstream=0), runner("D", seam_upstream=1)
    a, b = fix.state(step), up.state(step)
    nb, h = fix.nb, float(fix.case.params["h"])
    dv = np.hypot(a["u"][nb:] - b["u"][nb:], a["w"][nb:] - b["w"][nb:])
    far = _seam_distance(b["x"][nb:]) > 6 * h
    # the seam defect (0.0074 m/s2) acts near the seam: at least half a step's worth there
    # (measured 7.4e-7 m/s after 1 step, 2.3e-6 after 10: the missed pairs change as particles move)
    assert dv.max() > 0.5 * 0.0074 * 1e-4
    assert dv[far].max() < 1e-9 * step


@pytest.mark.parametrize("step", [1, 10, 100])
def test_seam_emulated_positions_within_envelope(step):
    """Within upstream's single-vs-double envelope of the dam break at that step (A vs
    A_fp64, the only float64 reference; the channel flow is far slower)."""
    r = runner("D", seam_upstream=1)
    d = particle_differences(r.state(step), ref_snapshot("D", step), r.nb, period=PERIOD)
    env = particle_differences(ref_snapshot("A_fp64", step), ref_snapshot("A", step), runner("A").nb)
    assert d["dr_max"] <= env["dr_max"], (d, env)
