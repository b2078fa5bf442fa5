"""Results are bitwise identical with OMP_NUM_THREADS=1 and 2 (gather-form pair loops)."""
import os
import subprocess
import sys

import numpy as np
import pytest

SCRIPT = r"""
import sys, numpy as np, sphysics_rough as sr
from sphysics_rough.case import load_case
out = {}
for name, until, over, tag in (("dambreak", 0.04, {}, "dambreak"), ("poiseuille", 0.5, {}, "poiseuille"),
                               ("still_water", 0.05, {}, "still_water"), ("dambreak3d", 0.03, {}, "dambreak3d"),
                               ("poiseuille3d", 0.3, {}, "poiseuille3d"),
                               ("condition8", 0.1, {"physics.shifting": 2.0, "physics.density_diffusion": 0.1},
                                "condition8"),
                               ("dambreak3d", 0.03, {"physics.pair_precision": "single"}, "dambreak3d_single"),
                               # the quadratic SPS stress in 3D, with the symmetry plane's mirror images
                               ("condition8", 0.01, {"physics.sps_nonlinear": 1.0}, "condition8_3d_nl")):
    cfg = load_case(name, quick=True, overrides=over, dim=3 if tag.endswith("3d_nl") else None)
    sim = sr.Simulation(cfg)
    sim.run(until=until, output_every=until, progress=False)
    for k, v in sim.state().items():
        out[f"{tag}_{k}"] = v
    out[f"{tag}_step"] = np.array([sim.step])
np.savez(sys.argv[1], threads=np.array([sr.max_threads()]), **out)
"""


def run_with_threads(n, path):
    env = dict(os.environ, OMP_NUM_THREADS=str(n))
    subprocess.run([sys.executable, "-c", SCRIPT, str(path)], env=env, check=True, timeout=600)
    return np.load(path)


def test_bitwise_identical_with_one_and_two_threads(tmp_path):
    one = run_with_threads(1, tmp_path / "t1.npz")
    two = run_with_threads(2, tmp_path / "t2.npz")
    assert one["threads"][0] == 1 and two["threads"][0] == 2
    keys = [k for k in one.files if k != "threads"]
    assert keys
    for k in keys:
        assert np.array_equal(one[k], two[k]), f"{k} differs between 1 and 2 threads"
