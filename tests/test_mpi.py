"""One run over several MPI ranks (sph_parallel) gives the one-process answer, bitwise.

Each test runs tests/mpi_worker.py once on one process and under mpirun on N ranks
(oversubscribed: CI has 2 cores) and compares the states after the steps, in original
particle order. The scenes cover a closed tank (dam break), the periodic seam with migration
(2D channel), the calibrated 2D condition 8 (warm start, resolved stress: the fixed-point row
sums), the 3D preset (symmetry plane), a slab without fluid, halo completeness against a
brute-force neighbour search, and a failure on one rank.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

WORKER = Path(__file__).with_name("mpi_worker.py")
MPIRUN = shutil.which("mpirun")


def _mpi_ready() -> str:
    """'' where this build can run on ranks, else why not."""
    if MPIRUN is None:
        return "mpirun not found (tools/setup.sh installs OpenMPI)"
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return "mpi4py not installed (tools/setup.sh installs it)"
    from sphysics_rough.core._binding import CoreSolver
    if not CoreSolver().parallel_info()["built_with_mpi"]:
        return "the core was built without MPI (reinstall with OpenMPI present)"
    return ""


REASON = _mpi_ready()
# CI installs OpenMPI (tools/setup.sh): there a missing MPI is a failure, not a skip
if REASON and os.environ.get("CI"):
    pytest.fail(f"CI must run the MPI tests: {REASON}", pytrace=False)
pytestmark = pytest.mark.skipif(bool(REASON), reason=REASON)

ENV = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
       "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1"}


def run(scene: str, steps: int, out: Path, ranks: int = 0, *extra: str) -> dict:
    """The worker on one process (ranks = 0) or on `ranks` ranks; its .npz as a dict."""
    cmd = [sys.executable, str(WORKER), scene, str(steps), str(out), *extra]
    if ranks:
        cmd = [MPIRUN, "-n", str(ranks), "--oversubscribe"] + cmd
    else:
        cmd.append("--serial")
    done = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    with np.load(out) as data:
        return {key: data[key] for key in data.files}


def assert_bitwise(one: dict, many: dict) -> None:
    assert int(one["step"]) == int(many["step"])
    assert float(one["time"]) == float(many["time"])
    for key in ("pos", "vel", "rho", "press", "mass", "kind", "diagnostics"):
        assert one[key].shape == many[key].shape, key
        assert np.array_equal(one[key], many[key]), f"{key} differs by {np.max(np.abs(one[key] - many[key]))}"


@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_periodic_channel_bitwise_on_ranks(tmp_path, ranks):
    """The 2D channel: the periodic seam between the first and last slab, particles migrating
    at every rebuild (300 steps, some 46 rebuilds)."""
    one = run("channel2d", 300, tmp_path / "one.npz")
    many = run("channel2d", 300, tmp_path / "many.npz", ranks, "--halo-check")
    assert_bitwise(one, many)
    assert len(many["owned"]) == ranks
    assert many["owned"].sum() == len(one["rho"])       # every particle owned once
    assert np.all(many["missing"] == 0)                 # every neighbour within 2h held
    assert many["rebuilds"].min() > 10                  # the list was rebuilt (migration happened)
    if ranks > 1:
        assert np.all(many["halo"] > 0)


def test_dam_break_with_a_slab_without_fluid(tmp_path):
    """The closed tank on 7 ranks: the last slab (the dry end of the tank) holds walls only."""
    one = run("dambreak", 200, tmp_path / "one.npz")
    many = run("dambreak", 200, tmp_path / "many.npz", 7)
    assert_bitwise(one, many)
    assert many["owned_fluid"].min() == 0


def test_rebalanced_slabs_keep_the_answer(tmp_path):
    """The dam break on 4 ranks for 600 steps: the water moves, the slabs' costs drift apart and
    the slab boundaries move (measured pair-loop time per column); the answer stays bitwise and
    every neighbour within 2h is held where it is needed."""
    one = run("dambreak", 600, tmp_path / "one.npz")
    many = run("dambreak", 600, tmp_path / "many.npz", 4, "--halo-check")
    assert_bitwise(one, many)
    assert many["rebalances"].min() >= 1
    assert np.all(many["missing"] == 0)


def test_condition8_bitwise_on_two_ranks(tmp_path):
    """The calibrated 2D case from its warm start: the resolved stress of each row is a sum over
    both slabs (sph_exact_sum), the same bits as on one process."""
    one = run("condition8", 150, tmp_path / "one.npz")
    many = run("condition8", 150, tmp_path / "many.npz", 2)
    assert_bitwise(one, many)


def test_3d_preset_bitwise_on_two_ranks(tmp_path):
    """The 3D preset (symmetry plane at the centreline) on two ranks."""
    one = run("channel3d", 60, tmp_path / "one.npz")
    many = run("channel3d", 60, tmp_path / "many.npz", 2, "--halo-check")
    assert_bitwise(one, many)
    assert np.all(many["missing"] == 0)


def test_3d_blocks_across_x_and_y_bitwise(tmp_path):
    """The 3D preset on 4 ranks as 2 x 2 blocks (x and the lateral y split; the symmetry plane
    in the upper y blocks) and as 4 lateral slabs: bitwise, every neighbour within 2h held."""
    one = run("channel3d", 60, tmp_path / "one.npz")
    for slabs_x, grid in ((2, (2, 2)), (1, (1, 4))):
        many = run("channel3d", 60, tmp_path / f"many{slabs_x}.npz", 4, "--halo-check", "--slabs-x", str(slabs_x))
        assert_bitwise(one, many)
        assert (int(many["ranks_x"][0]), int(many["ranks_y"][0])) == grid
        assert np.all(many["missing"] == 0)


def test_3d_run_folder_with_probes_on_2x2_blocks(tmp_path):
    """Simulation.run of the 3D preset with its velocity and wave probes on 2 x 2 blocks: the run
    folder (probes.h5 included) is the one-process folder."""
    one, many = tmp_path / "one", tmp_path / "many"
    run("channel3d_probes", 12, tmp_path / "x.npz", 0, "--run-dir", str(one))
    run("channel3d_probes", 12, tmp_path / "x.npz", 4, "--run-dir", str(many), "--slabs-x", "2")
    assert_same_files(one, many, ["checkpoint.h5", "diagnostics.h5", "probes.h5"])


def test_a_failure_on_one_rank_stops_every_rank_with_its_message(tmp_path):
    """A density out of its window in one slab only: every rank stops at the same step with the
    message of the rank that holds the particle, none waits in a collective (the timeout)."""
    overrides = ("--overrides", "time.rho_max_ratio=1.011")
    one = run("dambreak", 300, tmp_path / "one.npz", 0, *overrides)
    many = run("dambreak", 300, tmp_path / "many.npz", 3, *overrides)
    assert int(many["step"]) == int(one["step"]) < 300
    assert len(set(many["errors"].tolist())) == 1
    assert many["errors"][0] == one["errors"][0]
    assert "density of particle" in many["errors"][0]


def _h5_tree(path: Path) -> dict:
    import h5py
    out = {}
    with h5py.File(path, "r") as fh:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name.split("/")[-1] not in ("wall_time", "particle_steps_per_s"):
                out[name] = obj[()]
        fh.visititems(visit)
    return out


def assert_same_files(one: Path, many: Path, names: list[str]) -> None:
    """The named files and every snapshot: the same datasets, numbers bitwise (NaN where NaN)."""
    names = names + [f"snapshots/{p.name}" for p in (one / "snapshots").iterdir()]
    assert len(names) >= 5
    for name in names:
        a, b = _h5_tree(one / name), _h5_tree(many / name)
        assert a.keys() == b.keys(), name
        for key in a:
            if a[key].dtype.kind in "fiu":
                assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), f"{name}:{key}"


def test_run_folder_is_the_one_process_folder(tmp_path):
    """Simulation.run on 3 ranks writes the files of the run on one process: snapshots,
    diagnostics and the checkpoint (rank 0 gathers, in the one-process order), every dataset
    bitwise but the wall-clock columns."""
    one, many = tmp_path / "one", tmp_path / "many"
    run("channel2d", 40, tmp_path / "x.npz", 0, "--run-dir", str(one))
    run("channel2d", 40, tmp_path / "x.npz", 3, "--run-dir", str(many))
    files = sorted(p.relative_to(one) for p in one.rglob("*.h5"))
    assert len(files) >= 6 and sorted(p.relative_to(many) for p in many.rglob("*.h5")) == files
    for name in files:
        a, b = _h5_tree(one / name), _h5_tree(many / name)
        assert a.keys() == b.keys(), name
        for key in a:
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), f"{name}:{key}"


def test_case_runner_on_two_ranks_writes_the_one_process_folder(tmp_path):
    """`mpirun -n 2 python -m sphysics_rough.case condition8 --quick`: the same snapshots,
    diagnostics, checkpoint and probes (velocity and wave probes, each sampled by the rank whose
    slab holds it) as the same command on one process."""
    common = ["-m", "sphysics_rough.case", "condition8", "--quick", "--until", "0.06", "--no-progress"]
    one, many = tmp_path / "one", tmp_path / "many"
    done = subprocess.run([sys.executable, *common, "--out", str(one)], env=ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    done = subprocess.run([MPIRUN, "-n", "2", "--oversubscribe", sys.executable, *common, "--out", str(many)],
                          env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert done.stdout.count("done: t =") == 1          # rank 0 speaks for the run
    assert "split over 2 ranks" in done.stdout
    assert_same_files(one, many, ["checkpoint.h5", "diagnostics.h5", "probes.h5"])


def test_checkpoint_of_two_ranks_resumes_on_three_as_on_one_process(tmp_path):
    """A run on 2 ranks, resumed on 3 (the checkpoint is the one-process file; the decomposition
    adopts its neighbour list as it stands): every file as the run on one process resumed on one."""
    common = ["-m", "sphysics_rough.case", "condition8", "--quick", "--no-progress"]
    one, many = tmp_path / "one", tmp_path / "many"
    mpi = [MPIRUN, "--oversubscribe", "-n"]
    for cmd in ([sys.executable, *common, "--until", "0.04", "--out", str(one)],
                [sys.executable, "-m", "sphysics_rough.case", "--resume", str(one), "--until", "0.08", "--no-progress"],
                [*mpi, "2", sys.executable, *common, "--until", "0.04", "--out", str(many)],
                [*mpi, "3", sys.executable, "-m", "sphysics_rough.case", "--resume", str(many), "--until", "0.08",
                 "--no-progress"]):
        done = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, " ".join(cmd) + "\n" + done.stdout[-2000:] + done.stderr[-2000:]
    assert_same_files(one, many, ["checkpoint.h5", "diagnostics.h5", "probes.h5"])


def test_a_sweep_gives_each_member_two_ranks(tmp_path):
    """`sweep --ranks 2`: each run its own mpirun of 2 ranks; the table's U is the one-rank
    sweep's, bitwise (the same runs, split)."""
    common = [sys.executable, "-m", "sphysics_rough", "sweep", "condition8", "--quick", "--until", "0.04",
              "--output-every", "0.01",
              "--set", "bed.drag_cd=0.3,0.5", "--workers", "1", "--no-figures", "--no-progress"]
    tables = {}
    for ranks in (1, 2):
        out = tmp_path / f"sweep{ranks}"
        done = subprocess.run(common + ["--out", str(out), "--ranks", str(ranks)], env=ENV, capture_output=True,
                              text=True, timeout=900)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        import pandas as pd
        tables[ranks] = pd.read_csv(out / "results.csv")
    one, two = tables[1], tables[2]
    assert list(one.status) == ["ok", "ok"] and list(two.status) == ["ok", "ok"]
    assert np.array_equal(one.bulk_u.to_numpy(), two.bulk_u.to_numpy())
    assert (two.get("ranks", pd.Series([2, 2])) == 2).all()


def test_sigterm_on_ranks_checkpoints_and_resumes_on_one_process(tmp_path):
    """SIGTERM to mpirun (as a scheduler sends it) mid-run: every rank stops at the same step,
    rank 0 writes the checkpoint and says how to resume; resumed on one process, the run ends
    with the state of the uninterrupted run, bitwise."""
    import signal
    import time as _time
    import h5py
    common = ["-m", "sphysics_rough.case", "condition8", "--quick", "--until", "2", "--no-progress"]
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    done = subprocess.run([sys.executable, *common, "--out", str(ref)], env=ENV, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    proc = subprocess.Popen([MPIRUN, "-n", "2", "--oversubscribe", sys.executable, *common, "--out", str(cut)],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = _time.monotonic() + 120
    while not (cut / "snapshots").is_dir() or len(list((cut / "snapshots").glob("snap_*.h5"))) < 2:
        assert proc.poll() is None and _time.monotonic() < deadline, "the run ended before the signal"
        _time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode != 0, "the run was not interrupted"
    assert "run interrupted" in err and "--resume" in err, f"exit {proc.returncode}: {err[-2000:]!r} {out[-1000:]!r}"
    done = subprocess.run([sys.executable, "-m", "sphysics_rough.case", "--resume", str(cut), "--no-progress"],
                          env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    last = sorted((ref / "snapshots").glob("snap_*.h5"))[-1].name
    with h5py.File(ref / "snapshots" / last) as a, h5py.File(cut / "snapshots" / last) as b:
        for key in ("pos", "vel", "rho"):
            assert np.array_equal(a[key][()], b[key][()]), key


def test_more_ranks_than_the_domain_holds_is_refused_in_one_line(tmp_path):
    """8 ranks for a 2D domain of 7 neighbour-cell columns: the run is refused on every rank with
    one line (the reason and the way out), exit 2, no rank left waiting, no traceback."""
    done = subprocess.run([MPIRUN, "-n", "8", "--oversubscribe", sys.executable, "-m", "sphysics_rough.case",
                           "condition8", "--quick", "--set", "geometry.dx=0.02", "--until", "0.05", "--no-progress",
                           "--out", str(tmp_path / "run")], env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("error:")]
    assert lines and "too many ranks" in lines[0] and "use fewer ranks" in lines[0]
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr
