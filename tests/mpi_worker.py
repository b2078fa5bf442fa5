"""One scene run for tests/test_mpi.py: on one process (--serial) or split over the ranks that
mpirun started; rank 0 writes the state after the steps (original particle order) to an .npz.

usage: python tests/mpi_worker.py SCENE STEPS OUT.npz [--serial] [--threads T]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

# the scenes: a case, the quick variant or not, the dimension, overrides (no probes: they are not
# split over ranks yet)
NO_PROBES = {"probes.velocity": [], "probes.wave": []}
SCENES = {
    "dambreak": ("dambreak", True, None, {}),
    "channel2d": ("condition8", True, None, {**NO_PROBES, "flow.warm_start": ""}),
    "condition8": ("condition8", False, None, NO_PROBES),
    "channel3d": ("condition8", True, 3, NO_PROBES),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", choices=list(SCENES))
    ap.add_argument("steps", type=int)
    ap.add_argument("out")
    ap.add_argument("--serial", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--overrides", default="", help="extra KEY=VALUE,... (numbers)")
    args = ap.parse_args(argv)

    import sphysics_rough as sr
    from sphysics_rough.case import load_case

    case, quick, dim, overrides = SCENES[args.scene]
    overrides = dict(overrides)
    for item in filter(None, args.overrides.split(",")):
        key, value = item.split("=")
        overrides[key] = float(value)
    cfg = load_case(case, quick=quick, dim=dim, overrides=overrides or None)
    sim = sr.Simulation(cfg, threads=args.threads)
    comm, rank, info = None, 0, {}
    if not args.serial:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD
        rank = comm.Get_rank()
        info = sim.start_parallel(comm)
    sim.advance(1e30, args.steps)
    diag = sim._core.diagnostics()
    state = sim.gather_state()
    if comm is not None:
        info = sim.parallel_info()
        infos = comm.gather(info, root=0)
    else:
        infos = [info]
    if rank == 0:
        np.savez(args.out, **state, time=sim.time, step=sim.step,
                 diagnostics=np.array([diag[k] for k in sorted(diag)]),
                 owned=np.array([i.get("owned", 0) for i in infos]),
                 halo=np.array([i.get("halo", 0) for i in infos]),
                 rebuilds=np.array([i.get("rebuilds", 0) for i in infos]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
