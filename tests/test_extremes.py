"""Stability at the extremes: every edge of sphysics_rough.studies.stability.EDGES either completes
(density inside its window, no particle lost, bounded kinetic energy) or is rejected before it
starts with a message naming the limit, and the test asserts which of the two it is."""
import math

import pytest

from sphysics_rough.studies import stability

pytestmark = pytest.mark.extremes


@pytest.mark.parametrize("edge", stability.EDGES, ids=[e.label for e in stability.EDGES])
def test_edge_completes_or_is_rejected_as_declared(edge):
    out = stability.run_edge(edge)
    assert out.status == edge.expect, f"{edge.label}: {out.status} ({out.message})"
    if edge.expect == "rejected":
        assert edge.match in out.message and out.steps == 0
        assert "must" in out.message or "allowed" in out.message    # it states the limit
    else:
        assert out.steps > 0 and math.isfinite(out.rho_min) and math.isfinite(out.rho_max)
        assert 0.8 * 1000 <= out.rho_min and out.rho_max <= 1.25 * 1000
        assert out.speed_ratio < stability.SPEED_BOUND


def test_every_swept_parameter_has_a_stable_and_a_rejected_edge():
    params = {e.parameter for e in stability.EDGES}
    for p in params:
        kinds = {e.expect for e in stability.EDGES if e.parameter == p}
        assert kinds == {"stable", "rejected"}, p
