"""Parameter sweeps on Dask distributed (sphysics_rough.studies.sweep) and the calibration built on them
(sphysics_rough.studies.calibrate): tiny rough-channel runs of a few hundredths of a second."""
from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sphysics_rough.core import io
from sphysics_rough.instruments import metrics
from sphysics_rough.studies.calibrate import USABLE_CONDITIONS, calibrate, minimise_on_grids, objective_table
from sphysics_rough.studies.engine import dask_client
from sphysics_rough.studies.sweep import (config_hash, load_sweep_file, main, plan, resolve_name, split_values,
                                          sweep)

REPO = Path(__file__).resolve().parents[1]
TINY = dict(quick=True, until=0.05, output_every=0.01)      # condition 8 at dx 10 mm: 680 particles
CDS = [0.5, 0.76, 1.0]
TIMING = ["wall_s", "particle_steps_per_s", "run_dir"]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "cd"
    frame = sweep("condition8", {"bed.drag_cd": CDS}, out=out, workers=2, progress=False, **TINY)
    return out, frame


# -- names, values, hashes ----------------------------------------------------------------------
def test_parameter_names_resolve_with_aliases_and_clear_errors():
    assert resolve_name("bed.drag_cd") == "bed.drag_cd"
    assert resolve_name("roughness.cd") == "bed.drag_cd"          # the name
    with pytest.raises(ValueError, match=r"unknown parameter 'bed.cdd'.*drag_cd.*drag_fraction"):
        resolve_name("bed.cdd")
    with pytest.raises(ValueError, match=r"unknown parameter 'bogus.x'.*physics.sps_blend"):
        resolve_name("bogus.x")
    assert split_values("0.3,0.5,1") == [0.3, 0.5, 1]
    assert split_values("[0, -9.81],[0.0, -9.7]") == [[0, -9.81], [0.0, -9.7]]
    with pytest.raises(ValueError, match="empty value"):
        split_values("0.3,,0.5")


def test_hash_identifies_the_full_configuration():
    runs = plan("condition8", {"bed.drag_cd": [1]}, quick=True)
    same = plan("condition8", {"bed.drag_cd": [1.0]}, quick=True)
    assert runs[0].hash == same[0].hash                           # an int for a float: the same run
    other = plan("condition8", {"bed.drag_cd": [1.0]}, {"time.end_time": 0.5}, quick=True)
    assert other[0].hash != same[0].hash                          # any parameter changes the hash
    assert config_hash(same[0].config) == same[0].hash
    with pytest.raises(ValueError, match="same configuration"):
        plan("condition8", {"bed.drag_cd": [1, 1.0]}, quick=True)


# -- a local sweep -----------------------------------------------------------------------------------
def test_three_tiny_runs_give_three_rows_and_three_output_folders(local_sweep):
    out, frame = local_sweep
    assert len(frame) == 3 and list(frame["bed.drag_cd"]) == CDS
    assert (frame.status == "ok").all(), frame.error.tolist()
    assert frame.hash.nunique() == 3
    folders = sorted(p.name for p in (out / "runs").iterdir())
    assert folders == sorted(frame.hash)
    for row in frame.itertuples():
        run = Path(row.run_dir)
        assert (run / "diagnostics.h5").is_file() and len(io.list_snapshots(run)) == 6
        diag = io.read_diagnostics(run)
        late = diag[diag.time >= 0.5 * diag.time.iloc[-1]]
        assert row.bulk_u == pytest.approx(late.bulk_u.mean(), rel=1e-12)
        assert row.bulk_u_error == pytest.approx(row.bulk_u / 0.43 - 1, rel=1e-12)   # Table 3.1: U = 0.43
        assert row.particles == 680 and row.steps > 100
        assert row.particle_steps_per_s == pytest.approx(row.particles * row.steps / row.wall_s, rel=1e-9)
        assert 0 < row.profile_rmse < 0.05 and np.isfinite(row.u_star)
    # more drag, slower flow: the bulk velocity falls monotonically with C_D
    assert np.all(np.diff(frame.bulk_u.to_numpy()) < 0)
    on_disk = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(on_disk, frame, check_dtype=False)
    assert len(pd.read_csv(out / "results.csv")) == 3
    assert (out / "figures" / "bulk_u_vs_bed_drag_cd.png").is_file()


def test_rerunning_the_sweep_does_no_work(local_sweep):
    out, frame = local_sweep
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*") if p.is_file()}
    again = sweep("condition8", {"bed.drag_cd": CDS}, out=out, workers=2, progress=False, figures=False, **TINY)
    assert again.attrs["submitted"] == 0
    pd.testing.assert_frame_equal(again, frame)
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*") if p.is_file()} == stamps
    # the same through the command line and a TOML sweep file
    spec = out.parent / "sweep.toml"
    spec.write_text('case = "condition8"\nquick = true\nuntil = 0.05\noutput_every = 0.01\n'
                    f'out = "{out}"\n[grid.bed]\ndrag_cd = {CDS}\n')
    assert load_sweep_file(spec)["grid"] == {"bed.drag_cd": CDS}
    assert main(["--file", str(spec), "--no-progress", "--no-figures", "--table", "cli"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "cli.parquet"), frame, check_dtype=False)
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*") if p.is_file()} == stamps


def test_rows_record_the_code_and_a_rerun_on_changed_code_says_so(local_sweep, tmp_path, capsys):
    from sphysics_rough.studies import engine
    src, frame = local_sweep
    here = engine.code_version()
    assert (frame.version == here["version"]).all() and (frame.commit == here["commit"]).all()
    out = tmp_path / "cd"
    shutil.copytree(src, out)
    runs = sorted((out / "runs").iterdir())
    older = json.loads((runs[0] / "result.json").read_text())
    older.update(version="0.0.9", commit="0123456789ab")           # a run made by an earlier release
    (runs[0] / "result.json").write_text(json.dumps(older))
    before = json.loads((runs[1] / "result.json").read_text())
    del before["version"], before["commit"]                         # one from before rows held the code
    (runs[1] / "result.json").write_text(json.dumps(before))
    capsys.readouterr()
    again = sweep("condition8", {"bed.drag_cd": CDS}, out=out, workers=1, progress=False, figures=False, **TINY)
    err = capsys.readouterr().err
    assert again.attrs["submitted"] == 0 and again.attrs["other_code"] == 2
    line = [ln for ln in err.splitlines() if "other code" in ln]
    assert len(line) == 1 and "2 recorded run(s)" in line[0] and "sphysics_rough 0.0.9 at 0123456789ab" in line[0]
    assert "before versions were recorded" in line[0] and "--rerun-changed" in line[0]
    assert set(again.version) == {here["version"], "0.0.9", ""}
    # asked to, the sweep runs those two again with this code
    fresh = sweep("condition8", {"bed.drag_cd": CDS}, out=out, workers=1, progress=False, figures=False,
                  rerun_changed=True, **TINY)
    assert fresh.attrs["submitted"] == 2 and fresh.attrs["other_code"] == 0
    assert (fresh.version == here["version"]).all() and (fresh.status == "ok").all()
    assert np.allclose(fresh.bulk_u, frame.bulk_u, rtol=1e-12)   # the same code, the same answers


def test_invalid_and_diverging_runs_are_failed_rows_and_the_others_succeed(local_sweep, tmp_path):
    out = tmp_path / "cd"
    shutil.copytree(local_sweep[0], out)
    with dask_client(workers=1) as client:
        _test_failures(out, dict(client=client, progress=False, figures=False, **TINY))


def _test_failures(out, opts):
    frame = sweep("condition8", {"bed.drag_cd": [0.76, -0.3, 1.3]}, out=out, **opts)
    assert frame.attrs["submitted"] == 1                          # 0.76 is cached, -0.3 never runs
    assert list(frame.status) == ["ok", "failed", "ok"]
    assert "bed.drag_cd = -0.3 is out of range: must be in [0, 10]" in frame.error[1]
    assert frame.bulk_u[2] < frame.bulk_u[0]
    # a run that blows up: a density bound below the hydrostatic density at the bed
    bad = sweep("condition8", {"time.rho_max_ratio": [1.0001]}, out=out, table="diverging", **opts)
    assert bad.status[0] == "failed" and "density" in bad.error[0] and math.isnan(bad.bulk_u[0])
    assert json.loads((Path(bad.run_dir[0]) / "result.json").read_text())["status"] == "failed"
    # recorded failures are not retried unless asked
    assert sweep("condition8", {"time.rho_max_ratio": [1.0001]}, out=out, table="diverging",
                 **opts).attrs["submitted"] == 0
    retried = sweep("condition8", {"time.rho_max_ratio": [1.0001]}, out=out, table="diverging",
                    retry_failed=True, **opts)
    assert retried.attrs["submitted"] == 1 and retried.error[0] == bad.error[0]


# -- a separately started cluster -------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_scheduler_and_worker(tmp_path):
    """`dask scheduler` and `dask worker` processes on localhost, stopped after the test."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], cwd=tmp_path, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--no-nanny",
                                       "--nthreads", "1", "--no-dashboard", "--local-directory", str(tmp_path)],
                                      cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        from distributed import Client
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(1, timeout=60)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_sweep_on_a_separate_scheduler_gives_identical_results(local_sweep, dask_scheduler_and_worker, tmp_path):
    out_local, local = local_sweep
    remote = sweep("condition8", {"bed.drag_cd": CDS}, out=tmp_path / "remote", scheduler=dask_scheduler_and_worker,
                   progress=False, figures=False, **TINY)
    assert remote.attrs["submitted"] == 3
    pd.testing.assert_frame_equal(remote.drop(columns=TIMING), local.drop(columns=TIMING))
    for h in local.hash:   # bitwise the same runs, not just the same summary numbers
        a = io.read_diagnostics(out_local / "runs" / h)
        b = io.read_diagnostics(tmp_path / "remote" / "runs" / h)
        cols = [c for c in a.columns if c not in ("wall_time", "particle_steps_per_s")]
        pd.testing.assert_frame_equal(a[cols], b[cols], check_exact=True)


# -- calibration ---------------------------------------------------------------------------------------
def test_grid_minimiser_finds_known_minima():
    calls = []

    def quadratic(xs):
        calls.append(list(xs))
        return [(x - 0.63) ** 2 + 0.01 for x in xs]
    best, value, seen = minimise_on_grids(quadratic, 0.2, 1.5, points=5, rounds=2)
    assert best == pytest.approx(0.63, abs=1e-6) and value == pytest.approx(0.01)
    assert all(len(set(c)) == len(c) for c in calls) and sum(map(len, calls)) == len(seen)   # no repeats
    # not a parabola: found to within the last grid's spacing
    best, _, _ = minimise_on_grids(lambda xs: [abs(x - 0.41) ** 1.5 for x in xs], 0.2, 1.5, points=5, rounds=3)
    assert best == pytest.approx(0.41, abs=1.3 / 4 ** 4)
    # the minimum at the edge of the range, and failures (NaN) are never chosen
    assert minimise_on_grids(lambda xs: list(xs), 0.2, 1.5)[0] == pytest.approx(0.2)
    best, _, seen = minimise_on_grids(lambda xs: [math.nan if x < 0.9 else x for x in xs], 0.2, 1.5)
    assert best == pytest.approx(0.9, abs=0.05) and math.isinf(seen[0.2])
    with pytest.raises(ValueError, match="points"):
        minimise_on_grids(quadratic, 0.2, 1.5, points=2)
    with pytest.raises(ValueError, match="range"):
        minimise_on_grids(quadratic, 1.5, 0.2)


def test_objective_is_the_rms_over_conditions_and_failures_score_inf():
    runs = pd.DataFrame({"case": ["condition2", "condition8"] * 2, "bed.drag_cd": [0.5, 0.5, 1.0, 1.0],
                         "status": ["ok", "ok", "ok", "failed"], "bulk_u_error": [0.3, -0.4, 0.1, np.nan]})
    obj = objective_table(runs, "bed.drag_cd", "bulk_u_error")
    assert obj.objective[0] == pytest.approx(math.sqrt((0.09 + 0.16) / 2)) and math.isinf(obj.objective[1])
    with pytest.raises(ValueError, match="metric = 'nope'"):
        objective_table(runs, "bed.drag_cd", "nope")


def test_calibration_on_a_synthetic_metric_finds_its_minimum(tmp_path):
    """The whole calibrate pipeline (sweeps of real tiny runs, metric hook, objective, minimiser,
    predictions) with a metric whose minimum over C_D is known: (C_D - 0.63)^2."""
    from distributed import Client, LocalCluster

    @metrics.metric("synthetic")
    def synthetic(ctx):
        return {"synthetic": (ctx.config.bed.drag_cd - 0.63) ** 2}
    try:
        # in-process workers see the metric registered here (process workers would not)
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
                Client(cluster) as client:
            result = calibrate([8], "roughness.cd", 0.2, 1.5, predict=[2], metric="synthetic", points=3,
                               rounds=1, out=tmp_path, client=client, progress=False, quick=True, until=0.02,
                               output_every=0.01)
    finally:
        metrics.METRICS.pop("synthetic")
    choice = result["choice"]
    assert choice["param"] == "bed.drag_cd" and choice["value"] == pytest.approx(0.63, abs=1e-6)
    assert choice["objective"] == pytest.approx(0.0, abs=1e-10)
    pred = pd.read_csv(tmp_path / "predictions.csv")
    assert list(pred.case) == ["condition8", "condition2"] and list(pred.role) == ["calibration", "prediction"]
    assert (pred.status == "ok").all() and np.allclose(pred["bed.drag_cd"], 0.63)
    assert json.loads((tmp_path / "calibration.json").read_text())["value"] == choice["value"]
    with pytest.raises(ValueError, match="condition 4 is not uniform"):
        calibrate([2, 4], out=tmp_path)


def test_usable_conditions_match_table_3_1():
    table = pd.read_csv(REPO / "data" / "flume_conditions.csv")
    assert tuple(table.condition[table.usable == "yes"]) == USABLE_CONDITIONS


def test_command_lines_run_a_sweep_and_refuse_bad_input(tmp_path):
    """As a user types them (the module as __main__, whose task function Dask must still find)."""
    def cli(module, *args):
        return subprocess.run([sys.executable, "-m", f"sphysics_rough.{module}", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120, env=dict(os.environ, OMP_NUM_THREADS="1"))
    done = cli("studies.sweep", "condition8", "--quick", "--until", "0.02", "--output-every", "0.01", "--set",
               "roughness.cd=0.76", "--workers", "1", "--out", "sw", "--no-figures")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "sw" / "results.csv")
    expected = plan("condition8", {"bed.drag_cd": [0.76]}, {"time.end_time": 0.02, "time.output_every": 0.01},
                    quick=True)[0].hash
    assert list(table.status) == ["ok"] and table.hash[0] == expected and "1/1 done" in done.stderr
    bad = cli("studies.sweep", "condition8", "--set", "bed.cdd=1,2")
    assert bad.returncode == 2 and "unknown parameter 'bed.cdd': did you mean 'bed.drag_cd'? valid names in [bed] are" in bad.stderr
    bad = cli("studies.calibrate", "--conditions", "2,4")
    assert bad.returncode == 2 and "conditions = 4 is not allowed" in bad.stderr
