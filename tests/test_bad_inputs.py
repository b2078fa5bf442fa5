"""Bad inputs and faults end in one clear line (exit code 2) and touch nothing: the command-line
flags, a refused resume, a finished run, an output interval far below the time step."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

import sphysics_rough as sr
from sphysics_rough import io
from sphysics_rough.case import load_case


def cli(*args, cwd=None):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "sphysics_rough.case", *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=300)


@pytest.mark.parametrize("flags, words", [
    (["--until", "inf"], "--until inf is out of range"),
    (["--until", "nan"], "--until nan is out of range"),
    (["--until", "-1"], "--until -1.0 is out of range"),
    (["--output-every", "0"], "--output-every 0.0 is out of range"),
    (["--output-every", "inf"], "--output-every inf is out of range"),
    (["--threads", "0"], "--threads 0 is out of range"),
    (["--checkpoint-every", "-5"], "--checkpoint-every -5.0 is out of range"),
])
def test_cli_flags_out_of_range_exit_2_naming_the_flag(flags, words, tmp_path):
    proc = cli("still_water", "--quick", "--out", str(tmp_path / "run"), *flags)
    assert proc.returncode == 2
    assert words in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()


def test_api_until_must_be_finite():
    sim = sr.Simulation(load_case("still_water", quick=True))
    with pytest.raises(ValueError, match="until = inf is out of range"):
        sim.run(until=float("inf"), progress=False)


def test_output_interval_far_below_dt_ends_with_one_row_per_step(tmp_path):
    cfg = load_case("still_water", quick=True)
    sim = sr.Simulation(cfg, threads=1)
    diag = sim.run(until=20 * cfg.time.dt, output_every=1e-12, progress=False)
    assert sim.step >= 5
    assert not diag.time.duplicated().any()
    assert len(diag) == sim.step + 1   # the start and every step


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    proc = cli("still_water", "--quick", "--until", "0.05", "--out", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    return out


def _folder_state(run: Path) -> dict:
    return {p.relative_to(run): (p.stat().st_mtime_ns, p.stat().st_size) for p in run.rglob("*") if p.is_file()}


def test_resume_under_another_case_name_is_refused_before_touching(finished_run):
    before = _folder_state(finished_run)
    proc = cli("dambreak", "--resume", str(finished_run))
    assert proc.returncode == 2
    assert "holds a run of case 'still_water', not 'dambreak'" in proc.stderr and "nothing was changed" in proc.stderr
    assert _folder_state(finished_run) == before


def test_resuming_a_finished_run_says_how_to_extend_it(finished_run):
    before = _folder_state(finished_run)
    proc = cli("still_water", "--resume", str(finished_run))
    assert proc.returncode == 0, proc.stderr
    assert "the run is complete" in proc.stdout and "--until" in proc.stdout
    assert _folder_state(finished_run) == before


def test_resume_with_until_inf_is_refused(finished_run):
    proc = cli("still_water", "--resume", str(finished_run), "--until", "inf")
    assert proc.returncode == 2 and "--until inf is out of range" in proc.stderr


def test_extending_a_finished_run_continues_it(finished_run, tmp_path):
    import shutil
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    proc = cli("still_water", "--resume", str(run), "--until", "0.08", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert io.list_snapshots(run).time.max() >= 0.08 - 1e-9
