"""One scene run for tests/test_mpi.py: on one process (--serial) or split over the ranks that
mpirun started; rank 0 writes the state after the steps (original particle order) to an .npz.

usage: python tests/mpi_worker.py SCENE STEPS OUT.npz [--serial] [--threads T]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

# the scenes: a case, the quick variant or not, the dimension, overrides (no probes: the state is
# what these compare; tests/test_mpi.py runs the case runner with them)
NO_PROBES = {"probes.velocity": [], "probes.wave": []}
SCENES = {
    "dambreak": ("dambreak", True, None, {}),
    "channel2d": ("condition8", True, None, {**NO_PROBES, "flow.warm_start": ""}),
    "condition8": ("condition8", False, None, NO_PROBES),
    "channel3d": ("condition8", True, 3, NO_PROBES),
    "channel3d_probes": ("condition8", True, 3, {}),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", choices=list(SCENES))
    ap.add_argument("steps", type=int)
    ap.add_argument("out")
    ap.add_argument("--serial", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--overrides", default="", help="extra KEY=VALUE,... (numbers)")
    ap.add_argument("--slabs-x", type=int, default=0, help="ranks along x (0: chosen; the rest along y)")
    ap.add_argument("--run-dir", default="", help="Simulation.run into this folder (STEPS: simulated ms) instead")
    ap.add_argument("--halo-check", action="store_true",
                    help="check on every rank that each owned particle's neighbours within 2h are held there")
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
        info = sim.start_parallel(comm, args.slabs_x)
    if args.run_dir:
        until = sim.time + args.steps * 1e-3
        sim.run(until=until, output_every=(until - sim.time) / 4, output_dir=args.run_dir, progress=False)
        if rank == 0:
            np.savez(args.out, step=sim.step, time=sim.time)
        return 0
    error = ""
    try:
        sim.advance(1e30, args.steps)
    except sr.SimulationError as exc:
        error = str(exc)
    errors = comm.allgather(error) if comm is not None else [error]
    if any(errors):
        if rank == 0:
            np.savez(args.out, errors=np.array(errors), step=sim.step)
        return 0
    diag = sim._core.diagnostics()
    state = sim.gather_state()
    core = sim._core
    own = core.view("ghost") == 0
    info = sim.parallel_info() if comm is not None else {}
    info["owned_fluid"] = int(np.sum(own & (core.view("kind") == 0)))
    info["missing"] = halo_missing(sim, comm) if args.halo_check else -1
    infos = comm.gather(info, root=0) if comm is not None else [info]
    if rank == 0:
        np.savez(args.out, **state, time=sim.time, step=sim.step,
                 diagnostics=np.array([diag[k] for k in sorted(diag)]),
                 **{key: np.array([i.get(key, 0) for i in infos])
                    for key in ("owned", "halo", "rebuilds", "rebalances", "owned_fluid", "missing", "ranks_x",
                                "ranks_y")})
    return 0


def halo_missing(sim, comm) -> int:
    """Pairs within 2h of an owned particle (brute force over the whole run, minimum image on
    periodic axes) whose partner this rank does not hold, owned or as a halo copy: must be 0."""
    core = sim._core
    ids, pos = core.view("id").copy(), core.view("pos").T.copy()
    own = core.view("ghost") == 0
    every = comm.allgather((ids[own], pos[own]))
    all_ids = np.concatenate([e[0] for e in every])
    all_pos = np.concatenate([e[1] for e in every])
    opt = core.options
    periodic = np.asarray(opt.periodic)[:pos.shape[1]] == 1
    period = (np.asarray(opt.domain_max) - np.asarray(opt.domain_min))[:pos.shape[1]]
    held = set(ids.tolist())
    support = 2.0 * float(opt.h)
    missing = 0
    for x in pos[own]:
        d = all_pos - x
        d[:, periodic] -= period[periodic] * np.round(d[:, periodic] / period[periodic])
        near = all_ids[np.einsum("ij,ij->i", d, d) < support * support]
        missing += sum(1 for j in near.tolist() if j not in held)
    return missing


if __name__ == "__main__":
    sys.exit(main())
