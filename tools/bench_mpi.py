"""Strong scaling of one run over MPI ranks x OpenMP threads, side by side in one call.

usage: python tools/bench_mpi.py [--case condition8] [--dim 3] [--warmup 40] [--steps 200]
                                 [--configs 1x1 1x2 2x1] [--csv FILE]

Each configuration RANKSxTHREADS runs the same case in a process of its own (under mpirun for
more than one rank), from the packaged warm start where there is one (the developed flow, not the
lattice), without probes: `warmup` steps first, then `steps` timed steps. Reported: particle-steps
per second of the whole run, the speed-up against the first configuration, rank 0's time per
phase (sph_timers), and the largest time of any rank in the messages (reductions; particle
messages: halo refresh and migration) and in the rebuilds' packing and sorting, as fractions of
the step. Run it on an idle machine: two jobs on two cores ruin any timing.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time


def child(args) -> int:
    import numpy as np
    import sphysics_rough as sr
    from sphysics_rough.case import load_case
    from sphysics_rough.model.probe_kinds import PROBE_KINDS

    overrides = {f"probes.{kind}": [] for kind in PROBE_KINDS}
    overrides["flow.warm_start"] = args.warm_start
    cfg = load_case(args.case, dim=args.dim or None, overrides=overrides)
    sim = sr.Simulation(cfg, threads=args.threads)
    comm = None
    if args.ranks > 1:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD
        sim.start_parallel(comm)
    sim.advance(1e30, args.warmup)
    sim.reset_phase_seconds()
    before = sim._core.parallel_seconds()
    if comm is not None:
        comm.Barrier()
    t0 = time.perf_counter()
    sim.advance(1e30, args.steps)
    if comm is not None:
        comm.Barrier()
    wall = time.perf_counter() - t0
    after = sim._core.parallel_seconds()
    spent = {k: after[k] - before[k] for k in after}
    info = sim.parallel_info()
    row = {"wall": wall, "phases": sim.phase_seconds(), "messages": spent, "owned": info["owned"],
           "halo": info["halo"]}
    rows = comm.gather(row, root=0) if comm is not None else [row]
    if comm is None or comm.Get_rank() == 0:
        out = {"particles": int(sim.n_particles), "steps": args.steps, "wall": max(r["wall"] for r in rows),
               "phases": rows[0]["phases"],
               "messages": {k: max(r["messages"][k] for r in rows) for k in rows[0]["messages"]},
               "owned": [r["owned"] for r in rows], "halo": [r["halo"] for r in rows],
               "pair_forces_by_rank": [r["phases"].get("pair_forces", 0.0) for r in rows]}
        print("BENCH " + json.dumps(out))
    del np
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="condition8")
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--warm-start", default="auto", help="flow.warm_start of the runs (auto: the library's if any)")
    ap.add_argument("--warmup", type=int, default=40)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--configs", nargs="+", default=["1x1", "1x2", "2x1"])
    ap.add_argument("--csv", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--ranks", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args)

    import pandas as pd
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
    rows = []
    for config in args.configs:
        ranks, threads = (int(v) for v in config.split("x"))
        cmd = [sys.executable, __file__, "--child", "--case", args.case, "--dim", str(args.dim),
               "--warm-start", args.warm_start, "--warmup", str(args.warmup), "--steps", str(args.steps),
               "--ranks", str(ranks), "--threads", str(threads)]
        if ranks > 1:
            mpirun = shutil.which("mpirun")
            if mpirun is None:
                raise SystemExit("mpirun not found (tools/setup.sh installs OpenMPI)")
            cmd = [mpirun, "-n", str(ranks), "--oversubscribe", "--bind-to", "none", *cmd]
        done = subprocess.run(cmd, env={**env, "OMP_NUM_THREADS": str(threads)}, capture_output=True, text=True)
        line = next((ln for ln in done.stdout.splitlines() if ln.startswith("BENCH ")), None)
        if done.returncode != 0 or line is None:
            raise SystemExit(f"{config} failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
        r = json.loads(line[6:])
        step = r["wall"] / r["steps"]
        rows.append({"config": config, "ranks": ranks, "threads": threads, "particles": r["particles"],
                     "particle_steps_per_s": r["particles"] * r["steps"] / r["wall"],
                     "ms_per_step": 1e3 * step,
                     "reductions_frac": r["messages"]["reductions"] / r["wall"],
                     "particle_messages_frac": r["messages"]["particle_messages"] / r["wall"],
                     "rebuild_packing_frac": r["messages"]["rebuild_packing"] / r["wall"],
                     "halo_per_rank": sum(r["halo"]) / max(1, len(r["halo"])),
                     "owned_per_rank": sum(r["owned"]) / max(1, len(r["owned"])),
                     **{f"phase_{k}": v / r["wall"] for k, v in r["phases"].items()}})
        rows[-1]["pair_imbalance"] = max(r["pair_forces_by_rank"]) / (sum(r["pair_forces_by_rank"]) / ranks) - 1
        print(f"{config}: {rows[-1]['particle_steps_per_s'] / 1e6:.3f} M particle-steps/s; pair-force seconds by rank "
              f"{[round(v, 2) for v in r['pair_forces_by_rank']]}", flush=True)
    table = pd.DataFrame(rows)
    table["speedup"] = table.particle_steps_per_s / table.particle_steps_per_s.iloc[0]
    cols = ["config", "particles", "particle_steps_per_s", "speedup", "ms_per_step", "reductions_frac",
            "particle_messages_frac", "rebuild_packing_frac", "pair_imbalance", "owned_per_rank", "halo_per_rank"]
    with pd.option_context("display.width", 200, "display.float_format", "{:.4g}".format):
        print(table[cols].to_string(index=False))
    if args.csv:
        table.to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
