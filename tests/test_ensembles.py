"""Round-off ensembles: ``flow.realisation`` (a seeded 1e-9 m/s perturbation of the initial
velocity), the sweep's ``members`` axis and its ensemble table (mean, sd, standard error)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sphysics_rough.core.simulation import Simulation
from sphysics_rough.model import geometry
from sphysics_rough.model.cases import load_case
from sphysics_rough.studies import ensembles
from sphysics_rough.studies import sweep as sweep_module
from sphysics_rough.studies.ensembles import MEMBER_AXIS, ensemble_frame, resolved_difference
from sphysics_rough.studies.sweep import config_hash, main, sweep

TINY = dict(quick=True, until=0.03, output_every=0.01)      # condition 8 at dx 10 mm: 680 particles


def _member(k: int, case: str = "condition8"):
    cfg = load_case(case, quick=True).with_overrides({"flow.realisation": k})
    return cfg, geometry.generate(cfg)


def test_member_zero_is_the_case_and_a_member_is_a_seeded_tiny_velocity_change():
    _, plain = _member(0)
    cfg1, one = _member(1)
    _, again = _member(1)
    _, two = _member(2)
    fluid = plain.kind == geometry.FLUID
    for name in ("pos", "rho", "mass", "kind"):
        np.testing.assert_array_equal(getattr(one, name), getattr(plain, name))
    change = one.vel - plain.vel
    assert np.all(change[~fluid] == 0.0)                        # walls keep their velocity
    assert np.all(np.abs(change[fluid]) <= geometry.REALISATION_AMPLITUDE)
    assert np.all(change[fluid] != 0.0)                          # every fluid component moved
    assert np.abs(change[fluid]).mean() == pytest.approx(0.5 * geometry.REALISATION_AMPLITUDE, rel=0.05)
    np.testing.assert_array_equal(again.vel, one.vel)            # the same seed, the same member
    assert not np.array_equal(two.vel, one.vel)
    # member 0 keeps the hash that the run had before the parameter existed (recorded sweeps stand)
    data = load_case("condition8", quick=True).to_dict()
    assert data["flow"].pop("realisation") == 0
    assert config_hash(data) == config_hash(load_case("condition8", quick=True))
    assert config_hash(cfg1) != config_hash(load_case("condition8", quick=True))


def test_a_member_runs_as_a_perturbation_that_the_flow_carries():
    """The perturbation enters the dynamics (the members part) and stays at its own size over a
    few steps (it is no other run): max |v1 - v0| between 1e-12 and 1e-6 m/s after 60 steps."""
    states = []
    for k in (0, 1):
        cfg, _ = _member(k)
        sim = Simulation(cfg, threads=1)
        assert sim.advance(max_steps=60) == 60
        states.append(sim.state())
    dv = np.abs(states[1]["vel"] - states[0]["vel"]).max()
    dx = np.abs(states[1]["pos"] - states[0]["pos"]).max()
    assert 1e-12 < dv < 1e-6 and 0 < dx < 1e-6


def test_ensemble_table_and_resolved_differences_on_known_numbers():
    rows = []
    for cd, values in ((0.5, [0.40, 0.42, 0.44]), (1.0, [0.30, 0.31, math.nan])):
        for k, u in enumerate(values):
            rows.append({"bed.drag_cd": cd, MEMBER_AXIS: k, "status": "failed" if math.isnan(u) else "ok",
                         "bulk_u": u, "wall_s": 1.0})
    ens = ensemble_frame(pd.DataFrame(rows), ["bed.drag_cd", MEMBER_AXIS])
    assert list(ens["bed.drag_cd"]) == [0.5, 1.0]
    assert list(ens.members) == [3, 2] and list(ens.failed) == [0, 1]
    assert ens.bulk_u_mean.tolist() == pytest.approx([0.42, 0.305])
    assert ens.bulk_u_sd.tolist() == pytest.approx([0.02, 0.01 / math.sqrt(2)])
    assert ens.bulk_u_sem.tolist() == pytest.approx([0.02 / math.sqrt(3), 0.005])
    delta, se, resolved = resolved_difference([0.40, 0.42, 0.44], [0.30, 0.31])
    assert delta == pytest.approx(-0.115) and se == pytest.approx(math.sqrt(0.0004 / 3 + 0.00005 / 2))
    assert resolved
    delta, se, resolved = resolved_difference([0.40, 0.42, 0.44], [0.41, 0.44, 0.42])
    assert not resolved and abs(delta) < 2 * se
    # Welch's t-test, not a fixed 2 se: two members a side with equal scatter need 4.3 se (nu = 2)
    a, b = [0.0, 1.0], [2.5, 3.5]                      # delta 2.5, se sqrt(0.25 + 0.25) = 0.707: 3.5 se
    delta, se, resolved = resolved_difference(a, b)
    assert delta / se == pytest.approx(2.5 / math.sqrt(0.5)) and not resolved
    assert resolved_difference(a, [3.1, 4.1])[2]        # 4.4 se
    assert resolved_difference(a, b, confidence=0.8)[2]
    assert resolved_difference([1.0, 1.0], [2.0, 2.0]) == (1.0, 0.0, True)   # no scatter: it stands
    with pytest.raises(ValueError, match=r"confidence = 1.0 is out of range: must be in \(0, 1\)"):
        resolved_difference(a, b, confidence=1.0)
    with pytest.raises(ValueError, match="needs >= 2 members on each side, got 1 and 2"):
        resolved_difference([0.4, math.nan], [0.4, 0.5])


def test_a_sweep_with_members_writes_the_ensemble_table_and_refuses_bad_counts(tmp_path, monkeypatch):
    out = tmp_path / "ens"
    frame = sweep("condition8", {"bed.drag_cd": [0.5, 1.0]}, members=2, out=out, workers=2, progress=False, **TINY)
    assert list(frame[MEMBER_AXIS]) == [0, 1, 0, 1] and (frame.status == "ok").all(), frame.error.tolist()
    assert frame.hash.nunique() == 4
    ens = pd.read_csv(out / "results_ensemble.csv")
    assert list(ens["bed.drag_cd"]) == [0.5, 1.0] and list(ens.members) == [2, 2]
    for cd, row in zip((0.5, 1.0), ens.itertuples()):
        u = frame.loc[frame["bed.drag_cd"] == cd, "bulk_u"]
        assert row.bulk_u_mean == pytest.approx(u.mean(), rel=1e-12)
        assert row.bulk_u_sd == pytest.approx(u.std(ddof=1), rel=1e-9)
        assert 0 < row.bulk_u_sd < 1e-6                    # the members differ, by far less than C_D does
    assert (out / "figures" / "bulk_u_vs_bed_drag_cd.png").is_file()
    # the bed layer's vertical fluctuation (the canopy-top eddies' sign) is a metric of every row
    assert (frame.bed_w_rms > 0).all() and (frame.bed_w_rms < 0.05).all()
    assert frame.bed_w_rms_rel.tolist() == pytest.approx((frame.bed_w_rms / 0.044).tolist())   # Table 3.1 u*
    # a metric added after the runs: --refresh-metrics fills it from the folders without running them
    first = Path(frame.run_dir[0]) / "result.json"
    row = json.loads(first.read_text())
    first.write_text(json.dumps({k: v for k, v in row.items() if not k.startswith("bed_w_rms")}))
    stale = sweep("condition8", {"bed.drag_cd": [0.5, 1.0]}, members=2, out=out, progress=False, figures=False, **TINY)
    assert stale.attrs["submitted"] == 0 and np.isnan(stale.bed_w_rms[0])
    fresh = sweep("condition8", {"bed.drag_cd": [0.5, 1.0]}, members=2, out=out, progress=False, figures=False,
                  refresh_metrics=True, **TINY)
    assert fresh.attrs["submitted"] == 0 and fresh.bed_w_rms[0] == pytest.approx(frame.bed_w_rms[0], rel=1e-12)
    assert json.loads(first.read_text())["bed_w_rms"] == pytest.approx(frame.bed_w_rms[0], rel=1e-12)
    # the comparison: a table with mean +- sd, and the C_D difference resolved against the members' scatter
    points = ensembles.load_points([out], ["C_D 0.5", "C_D 1.0"])
    assert [len(m) for m in points.values()] == [2, 2]
    table = ensembles.comparison_table(points)
    assert "| members | 2 | 2 |" in table
    row = next(line for line in table.splitlines() if line.startswith("| U [m/s]: difference from C_D 0.5 |"))
    assert row.split(" | ")[1] == "(reference)" and row.split(" | ")[2].startswith("-")
    assert row.endswith("(resolved) |")
    assert ensembles.main([str(out), "--labels", "a", "b", "--figure", str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp.png").is_file()
    assert ensembles.main([str(out), "--labels", "only-one"]) == 2    # two points, one label
    # more members later: the table on disk lists the recorded members as finished before any new one runs
    seen = {}

    def capture(jobs, executor, **kw):
        seen["table"] = pd.read_csv(out / "results.csv")
        return []
    monkeypatch.setattr(sweep_module.studies, "run_study", capture)
    sweep("condition8", {"bed.drag_cd": [0.5, 1.0]}, members=3, out=out, workers=1, progress=False,
          figures=False, **TINY)
    assert list(seen["table"].status) == ["ok", "ok", "pending", "ok", "ok", "pending"]
    with pytest.raises(ValueError, match="members = 0 is out of range: must be an integer >= 1"):
        sweep("condition8", {}, members=0, out=out, progress=False, **TINY)
    with pytest.raises(ValueError, match="either members or a flow.realisation axis"):
        sweep("condition8", {"flow.realisation": [0, 1]}, members=2, out=out, progress=False, **TINY)
    with pytest.raises(SystemExit) as stop:
        main(["condition8", "--members", "0"])
    assert stop.value.code == 2
