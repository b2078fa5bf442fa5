"""The study engine (sphysics_rough.studies.engine): one job runner, its executors and the resumable study."""
import json
import math

import pytest

from sphysics_rough.instruments import metrics
from sphysics_rough.studies import engine as studies
from sphysics_rough.case import load_case


def _job(tmp_path, label="a", **over):
    cfg = load_case("condition8", quick=True, overrides={"geometry.length": 0.2, "probes.velocity": [],
                                                         "probes.wave": [], **over})
    return studies.Job(label=label, hash=label, config=cfg.to_dict(), run_dir=str(tmp_path / label),
                       until=0.04, output_every=0.02, columns={"note": "x"})


class CountingExecutor(studies.InlineExecutor):
    def __init__(self):
        self.ran = []

    def run(self, jobs, on_row, progress=False):
        self.ran += [j.label for j in jobs]
        super().run(jobs, on_row, progress)


def test_a_job_is_run_measured_and_recorded(tmp_path):
    job = _job(tmp_path)
    row = studies.run_study([job], studies.InlineExecutor())[0]
    assert row["status"] == "ok" and row["note"] == "x" and row["steps"] > 0 and row["particles"] > 0
    assert set(metrics.metric_columns()) <= set(row) and math.isfinite(row["bulk_u"])
    assert row["cpu_s"] > 0 and row["peak_rss_mb"] > 0 and row["particle_steps_per_s"] > 0
    assert json.loads((tmp_path / "a" / studies.RESULT_FILE).read_text())["bulk_u"] == row["bulk_u"]


def test_a_recorded_job_is_not_run_again_and_a_rejected_one_is(tmp_path):
    jobs = [_job(tmp_path, "a"), _job(tmp_path, "b", **{"physics.alpha": 0.31})]
    first = CountingExecutor()
    studies.run_study(jobs, first)
    again = CountingExecutor()
    rows = studies.run_study(jobs, again, done=lambda job, row: job.label != "b")
    assert first.ran == ["a", "b"] and again.ran == ["b"] and [r["label"] for r in rows] == ["a", "b"]


def test_an_invalid_job_is_a_failed_row_without_a_run(tmp_path):
    job = studies.Job(label="bad", config={}, run_dir=str(tmp_path / "bad"), error="physics.alpha = 99 is out of range")
    executor = CountingExecutor()
    row = studies.run_study([job], executor)[0]
    assert executor.ran == [] and row["status"] == "failed" and row["failure"] == "input"
    assert "physics.alpha" in row["error"] and (tmp_path / "bad" / studies.RESULT_FILE).is_file()


def test_a_run_the_core_stops_is_a_simulation_failure(tmp_path):
    """A density window too tight for the flow: the core stops the run; the row says so."""
    job = _job(tmp_path, "tight", **{"time.rho_max_ratio": 1.0001})
    row = studies.run_job(job)
    assert row["status"] == "failed" and row["failure"] == "simulation", row["error"]
    assert row["error_type"] == "DensityOutOfWindow"


def test_a_job_in_its_own_process_gives_the_inline_numbers(tmp_path):
    """Where a job runs does not change its result: the subprocess and the inline run agree bitwise."""
    inline = studies.run_job(_job(tmp_path / "inline"))
    sub = studies.run_study([_job(tmp_path / "sub")], studies.SubprocessExecutor())[0]
    assert sub["status"] == "ok", sub["error"]
    for col in ("steps", "simulated_s", "bulk_u", "u_star", "profile_rmse"):
        assert sub[col] == inline[col], col


def test_a_job_without_a_folder_keeps_its_diagnostics(tmp_path):
    job = _job(tmp_path)
    job.run_dir, job.chunks, job.max_steps = None, 4, 30
    row = studies.run_job(job)
    assert row["status"] == "ok" and row["steps"] <= 30 and len(row["diagnostics"]) >= 2
    assert not (tmp_path / "a").exists()


def test_the_subprocess_executor_needs_folders():
    job = studies.Job(label="x", config={})
    with pytest.raises(ValueError, match="run folder"):
        studies.SubprocessExecutor().run([job], lambda row: None)


def test_a_killed_job_goes_on_from_its_checkpoint_bitwise(tmp_path):
    """A study job whose earlier attempt was killed (its periodic checkpoint there, no result) goes
    on from that checkpoint, and ends bitwise where an uninterrupted run ends."""
    import numpy as np

    from sphysics_rough.core import io
    from sphysics_rough.core.simulation import Simulation
    from sphysics_rough.model.config import CaseConfig

    whole = studies.run_job(_job(tmp_path / "whole"))
    assert "resumed_from_s" not in whole
    job = _job(tmp_path / "killed")
    # the killed attempt: half of the run written into the job's folder, with its checkpoint
    Simulation(CaseConfig.from_dict(job.config)).run(until=0.02, output_every=job.output_every,
                                                      output_dir=job.run_dir, progress=False)
    row = studies.run_job(job)
    assert row["status"] == "ok" and row["resumed_from_s"] == pytest.approx(0.02, abs=2e-3)
    assert row["steps"] == whole["steps"] and row["bulk_u"] == whole["bulk_u"]
    runs = [tmp_path / "whole" / "a", tmp_path / "killed" / "a"]
    assert list(io.list_snapshots(runs[1]).time) == list(io.list_snapshots(runs[0]).time)
    last = [io.read_snapshot(io.list_snapshots(r).path.iloc[-1]) for r in runs]
    for name in ("x", "z", "u", "w", "rho"):
        assert np.array_equal(last[0][name].to_numpy(), last[1][name].to_numpy()), name
    # a checkpoint of another configuration is not taken up: the job starts again
    other = _job(tmp_path / "other")
    Simulation(CaseConfig.from_dict({**job.config, "time": {**job.config["time"], "cfl": 0.15}})).run(
        until=0.02, output_every=job.output_every, output_dir=other.run_dir, progress=False)
    again = studies.run_job(other)
    assert again["status"] == "ok" and "resumed_from_s" not in again and again["bulk_u"] == whole["bulk_u"]
