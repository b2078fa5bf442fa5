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
