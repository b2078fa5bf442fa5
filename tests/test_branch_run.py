"""tools/branch_run.py: a variant of a developed run from its checkpoint."""
import subprocess
import sys
from pathlib import Path

from sphysics_rough.core import checkpoint, io
from sphysics_rough.case import main as case_main
from sphysics_rough.model.config import CaseConfig

TOOL = Path(__file__).resolve().parents[1] / "tools" / "branch_run.py"


def _branch(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True, timeout=300)


def test_a_branch_continues_the_state_with_the_changed_physics(tmp_path):
    base = tmp_path / "base"
    assert case_main(["still_water", "--quick", "--until", "0.1", "--output-every", "0.05", "--out", str(base),
                      "--threads", "1", "--no-progress"]) == 0
    t0 = float(checkpoint.read_checkpoint(checkpoint.checkpoint_path(base))["attrs"]["time"])
    proc = _branch(base, "--out", tmp_path / "b", "--for", 0.05, "--threads", 1, "--set", "physics.alpha=0.2")
    assert proc.returncode == 0, proc.stderr
    cfg = CaseConfig.from_toml(tmp_path / "b" / "case.toml", resolved=True)
    assert cfg.physics.alpha == 0.2
    diag = io.read_diagnostics(tmp_path / "b")
    assert abs(diag.time.iloc[0] - t0) < 1e-9 and diag.time.iloc[-1] >= t0 + 0.05 - 1e-9


def test_a_branch_keeps_the_geometry(tmp_path):
    proc = _branch(tmp_path, "--out", tmp_path / "b", "--for", 1, "--set", "geometry.dx=0.01")
    assert proc.returncode == 2 and "keeps the run's geometry" in proc.stderr


def test_a_branch_with_a_realisation_is_a_tiny_seeded_change_of_the_state(tmp_path):
    """--set flow.realisation=K perturbs the restored fluid velocities by member K's 1e-9 m/s noise
    (in particle-id order); the control branch (no --set) keeps them bitwise."""
    import numpy as np

    base = tmp_path / "base"
    assert case_main(["condition8", "--quick", "--until", "0.02", "--output-every", "0.01", "--out", str(base),
                      "--threads", "1", "--no-progress"]) == 0
    first = {}
    member_1 = ["--set", "flow.realisation=1"]
    for name, extra in (("control", []), ("m1", member_1), ("m1b", member_1)):
        proc = _branch(base, "--out", tmp_path / name, "--for", 0.002, "--threads", 1, *extra)
        assert proc.returncode == 0, proc.stderr
        snap = io.read_snapshot(io.list_snapshots(tmp_path / name).path.iloc[0])   # the branch's start
        first[name] = snap.sort_values("id") if "id" in snap else snap
    base_last = io.read_snapshot(io.list_snapshots(base).path.iloc[-1])
    base_last = base_last.sort_values("id") if "id" in base_last else base_last
    fluid = (first["control"].kind == 0).to_numpy()
    for c in ("u", "w"):
        control, member = first["control"][c].to_numpy(), first["m1"][c].to_numpy()
        assert np.array_equal(control, base_last[c].to_numpy())             # the control starts where RUN ended
        change = member - control
        assert np.all(change[~fluid] == 0) and 0 < np.abs(change[fluid]).max() <= 1e-9 * (1 + 1e-6)
        assert np.array_equal(member, first["m1b"][c].to_numpy())          # the same member, the same start
