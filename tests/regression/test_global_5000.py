"""After 5000 steps (0.5 s) particle paths of float32 and float64 runs have parted in the
surge tongue (reference README: A vs A_fp64 max |dr| 2.2e-3 m, 1.3 % of the particles
beyond 1e-4 m), so the comparison is global: fluid kinetic and potential energy (as
upstream's ENERGY file), surge front and the mean pressure in 0.25 m bins holding at least 10 particles
(upstream_compare.MIN_BIN_COUNT: a bin with one splashed particle is that particle's
pressure, 2.2 kPa apart between upstream's own float32 and float64 runs), each within 1 % of
upstream (issue 3). Measured: A 5.6e-6 / 9.6e-7 / 1.1e-6 / 6.1e-4; C, the least damped,
3.7e-6 / 1.8e-6 / 1.7e-5 / 4.6e-3 (1.7e-2 if single-particle bins were counted)."""
from __future__ import annotations

import numpy as np
import pytest

from sphysics_rough.legacy.compare import global_differences, global_quantities
from upstream_runs import reference, runner

pytestmark = [pytest.mark.regression, pytest.mark.long]
GLOBAL_TOL = 0.01   # relative (issue 3)


@pytest.mark.parametrize("cfg", ["A", "B", "C", "E", "F", "G", "A15"])
def test_5000_steps_global_quantities(cfg):
    r = runner(cfg)
    ours = global_quantities(r.state(5000), r.nb)
    ref = reference(cfg)
    want = {k: (float(ref[f"g5000_{k}"]) if ref[f"g5000_{k}"].ndim == 0 else ref[f"g5000_{k}"])
            for k in ("ekin", "epot", "front", "pressure_bins")}
    diff = global_differences(ours, want)
    assert all(v < GLOBAL_TOL for v in diff.values()), diff


def test_D_1000_steps_mean_flow():
    """The channel after 1000 steps (0.1 s), seam emulated. Particle positions are not
    comparable here: upstream's float32 x absorbs steps below half an ulp (3e-8 m at
    x ~ 0.3 m), so at step 10 94 % and at step 100 50 % of its particles have not moved in x
    at all, against 0.5 g_x t^2 = 1.5e-6 m here (docs/upstream-differences.md, item 24),
    and after 1000 steps single particles differ by up to 1.8e-5 m. The mean flow is:
    mean streamwise velocity and mean displacement within 1 % (measured 2e-4 and 5e-4)."""
    from upstream_runs import ref_snapshot
    r = runner("D", seam_upstream=1)
    ours, ref = r.state(1000), ref_snapshot("D", 1000)
    nb = r.nb
    x0 = r.case.particles["x"][nb:]
    def displacement(x):
        d = x[nb:] - x0
        return float(np.mean(d - 0.5 * np.round(d / 0.5)))
    assert abs(np.mean(ours["u"][nb:]) / np.mean(ref["u"][nb:]) - 1.0) < GLOBAL_TOL
    assert abs(displacement(ours["x"]) / displacement(ref["x"]) - 1.0) < GLOBAL_TOL
