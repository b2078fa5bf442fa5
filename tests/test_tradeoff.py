"""The speed/accuracy study tool: Pareto front, convergence on refinement, the accuracy
metrics on a profile that is the log law exactly, and one tiny end-to-end study."""
import math

import numpy as np
import pandas as pd
import pytest

import sphysics_rough as sr
from sphysics_rough.core import io
from sphysics_rough.studies import tradeoff
from sphysics_rough.case import load_case


def test_pareto_front_keeps_only_undominated_runs():
    cost = np.array([1.0, 2.0, 3.0, 4.0, 0.5])
    error = np.array([5.0, 6.0, 2.0, 1.0, 9.0])
    # 0.5 (9), 1 (5), 3 (2), 4 (1) are undominated; 2 (6) is beaten by 1 (5)
    assert list(tradeoff.pareto_front(cost, error)) == [4, 0, 2, 3]


def test_refinement_change_and_convergence_statement():
    table = pd.DataFrame({"model": ["a"] * 3 + ["b"] * 2, "dx": [0.01, 0.008, 0.005, 0.01, 0.005],
                          "bulk_u": [0.40, 0.42, 0.425, 0.30, 0.33]})
    table["u_change_on_refinement"] = tradeoff.refinement_change(table)
    assert table.u_change_on_refinement[0] == pytest.approx(0.05)
    assert table.u_change_on_refinement[1] == pytest.approx(0.425 / 0.42 - 1)
    assert math.isnan(table.u_change_on_refinement[2])
    lines = tradeoff.convergence_statement(table)
    assert any(line.startswith("a: U converged") and "dx = 8 mm" in line for line in lines)
    assert any(line.startswith("b: U not converged") for line in lines)


def test_registry_metrics_of_an_exact_log_law_profile_are_zero(tmp_path):
    base = load_case("condition8", quick=True)
    cfg = base.with_overrides({"flow.u_star": base.flow.measured_u_star, "flow.ks": base.flow.measured_ks})
    sim = sr.Simulation(cfg)
    sim._record(0.0, 0.0)
    io.write_snapshot(tmp_path / "snapshots" / "snap_00000000.h5", sim.state(), time=0.0, step=0)
    from sphysics_rough.instruments import metrics
    m = metrics.compute_metrics(metrics.RunContext(cfg, tmp_path, sim.diagnostics(), average_from=0.0))
    assert m["profile_rmse"] < 1e-12                        # the start is the reference law
    assert m["profile_rmse_core_rel"] < 1e-12
    assert m["bulk_u_error"] == pytest.approx(m["bulk_u"] / cfg.flow.measured_u - 1.0)
    # a change below 0.1 h counts in the whole-depth RMSE only, one above it in both
    for band, in_core in (((0.0, 0.1), False), ((0.4, 0.6), True)):
        state = sim.state()
        y = state["pos"][:, -1] - cfg.datum
        lo, hi = (b * cfg.geometry.fill_depth for b in band)
        state["vel"][(state["kind"] == 0) & (y > lo) & (y < hi), 0] += 0.1
        io.write_snapshot(tmp_path / "snapshots" / "snap_00000000.h5", state, time=0.0, step=0)
        m = metrics.compute_metrics(metrics.RunContext(cfg, tmp_path, sim.diagnostics(), average_from=0.0))
        assert m["profile_rmse"] > 0.01
        assert (m["profile_rmse_core_rel"] > 0.01) == in_core


def test_tiny_study_end_to_end(tmp_path):
    out = tmp_path / "study"
    argv = ["condition8", "--dx", "0.02", "--closure", "laminar", "sps_modified", "--until", "0.3",
            "--output-every", "0.1", "--out", str(out)]
    assert tradeoff.main(argv) == 0
    table = pd.read_csv(out / "tradeoff.csv")
    assert len(table) == 2 and set(table.closure) == {"laminar", "sps_modified"}
    assert (table.status == "ok").all() and (table.steps > 0).all() and (table.peak_rss_mb > 0).all()
    assert np.isfinite(table[["bulk_u_error", "profile_rmse", "u_star_error", "wall_s", "cpu_s"]].to_numpy()).all()
    assert (out / "tradeoff_pareto.png").stat().st_size > 0 and "| run |" in (out / "tradeoff.md").read_text()
    # a second call keeps the finished runs
    mtime = (out / "runs" / table.label[0] / "result.json").stat().st_mtime
    assert tradeoff.main(argv) == 0
    assert (out / "runs" / table.label[0] / "result.json").stat().st_mtime == mtime


def test_study_rejects_a_spacing_that_does_not_fit_the_reach(capsys):
    assert tradeoff.main(["condition8", "--dx", "0.015", "--closure", "laminar", "--until", "0.3"]) == 2
    assert "multiple of geometry.dx" in capsys.readouterr().err
