"""Benchmark: the dam break with upstream SPHysics Case1 options, particle-steps per second.

Options as upstream Case1 (Wendland, predictor-corrector, artificial viscosity 0.3, dynamic
boundaries, body-centred lattice, h = 0.92 sqrt(2) dx, c0 = 10 sqrt(g 2 m)) with a fixed
dt = 1e-4 s, at dx = 0.03 and 0.015 m, with 1 and 2 OpenMP threads, every configuration in
this one process so the numbers compare. Baseline: upstream SPHysics 2D v2.2 measured on this
machine kind (upstream's own timing output, measured by this project: 586 k and 507 k particle-steps/s on one
core at dx = 0.03 and 0.015, Case1 with MLS filter and variable dt).

usage: python tools/bench.py [--steps N] [--dx 0.03 0.015] [--threads 1 2] [--no-slip] [--start T]

--start T times the steps after T seconds of simulated collapse (moving water, frequent
neighbour-list rebuilds) instead of from rest.

Condition cases (the flume physics, as the case defines it):

usage: python tools/bench.py --case condition8 [--dim 3] [--from RUN] [--variants default bare verlet]
                             [--threads 1 2] [--steps N] [--set key=value ...]

--from RUN starts every variant from the checkpoint of a developed run of the same case
(RUN/checkpoint.h5; the variant's physics on that particle state), so the timing sees the
developed flow (frequent neighbour-list rebuilds) rather than the lattice start. Variants:
default (the case as it is), bare (symmetric pressure, artificial viscosity 0.1, no shifting,
delta-SPH, density relaxation or drag: the bare pair loop), verlet (the case with upstream's
one-evaluation Verlet step), verlet_sync (Verlet with its corrections on both histories). Prints M particle-steps/s, M particle force evaluations/s and
the share of each phase of the step (the core's timers, sph_timers). The steps are timed in
--chunks parts: M_particle_steps_per_s is the best part (least disturbed by other load on a shared
machine), median_M the median.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

import sphysics_rough as sr
from sphysics_rough.case import EVALUATIONS_PER_STEP

UPSTREAM_PARTICLE_STEPS_PER_S = {0.03: 586e3, 0.015: 507e3}
CASE = Path(__file__).resolve().parents[1] / "cases" / "dambreak.toml"


def bench_one(dx: float, threads: int, steps: int, no_slip: bool, start: float) -> dict:
    cfg = sr.CaseConfig.from_toml(CASE).with_overrides({
        "geometry.dx": dx, "time.dt": 1.0e-4, "time.variable_dt": False,
        "time.wall_no_slip": no_slip, "time.end_time": 10.0})
    sim = sr.Simulation(cfg, threads=threads)
    warm = max(start, 5 * 1.0e-4)
    sim.run(until=warm, output_every=warm, progress=False)  # warm-up
    t0 = time.perf_counter()
    s0 = sim.step
    sim.run(until=sim.time + steps * 1.0e-4, output_every=steps * 1.0e-4, progress=False)
    wall = time.perf_counter() - t0
    nsteps = sim.step - s0
    rate = sim.n_particles * nsteps / wall
    return {"dx": dx, "threads": threads, "t_start": round(sim.time - nsteps * 1.0e-4, 4), "particles": sim.n_particles, "fluid": sim.initial.n_fluid,
            "steps": nsteps, "wall_s": round(wall, 3), "particle_steps_per_s": round(rate),
            "us_per_particle_step": round(1e6 / rate, 3),
            "vs_upstream_1core": round(rate / UPSTREAM_PARTICLE_STEPS_PER_S.get(dx, float("nan")), 2)}


VARIANTS = {
    "default": {},
    "bare": {"physics.pressure_gradient": "symmetric", "physics.viscosity": "artificial", "physics.alpha": 0.1,
             "physics.shifting": 0.0, "physics.density_diffusion": 0.0, "physics.density_relaxation": 0.0,
             "bed.drag_cd": 0.0, "bed.wall_drag_cd": 0.0},
    "verlet": {"time.integrator": "verlet", "time.verlet_sync": False},
    "verlet_sync": {"time.integrator": "verlet", "time.verlet_sync": True},
    # the condition cases' integrator before 2026-12-16 (two force evaluations per step)
    "predictor_corrector": {"time.integrator": "predictor_corrector", "time.verlet_sync": False},
}


def bench_case(name: str, dim: int | None, variant: str, threads: int, steps: int, start_run: str | None,
               sets: dict, label: str = "", chunks: int = 5) -> dict:
    from sphysics_rough.core import checkpoint
    from sphysics_rough.case import load_case

    cfg = load_case(name, dim=dim, overrides={**VARIANTS[variant], **sets})
    sim = sr.Simulation(cfg, threads=threads)
    if start_run is not None:
        ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(start_run))
        sim.restore_core(ckpt["arrays"], ckpt["attrs"])   # (the list is rebuilt: a warm-up follows)
        if sim.probes is not None and ckpt.get("probes") is not None:
            sim.probes.restore_state(ckpt["probes"], int(ckpt["attrs"]["step"]))
    warm = 20
    sim.advance(max_steps=warm)   # warm-up: first list build, caches
    if sim.probes is not None:
        sim.probes.flush()
    sim.reset_phase_seconds()
    t_sim0, s0 = sim.time, sim.step
    t0 = time.perf_counter()
    failed = ""
    # the steps in `chunks` equal chunks, each timed: the best chunk is the machine's speed with
    # the least interference (a shared VM's timings scatter by 10-20 %), the median its typical one
    chunk_rates = []
    per_chunk = max(1, steps // chunks)
    for _ in range(chunks):
        c0, cs = time.perf_counter(), sim.step
        left = per_chunk
        while left > 0:   # in calls of at most 200 steps, taking the probe samples as a run does
            k = min(left, 200)
            try:
                sim.advance(max_steps=k)
            except sr.SimulationError as exc:   # a variant unstable from this state: time what ran
                failed = str(exc)[:60]
                break
            if sim.probes is not None:
                sim.probes.flush()
            left -= k
        if sim.step > cs:
            chunk_rates.append(sim.n_particles * (sim.step - cs) / (time.perf_counter() - c0))
        if failed:
            break
    wall = time.perf_counter() - t0
    nsteps = sim.step - s0
    rate = float(np.max(chunk_rates)) if chunk_rates else 0.0
    median = float(np.median(chunk_rates)) if chunk_rates else 0.0
    evals = EVALUATIONS_PER_STEP[cfg.time.integrator]
    phases = sim.phase_seconds()
    timed = sum(phases.values())
    row = {"build": label, "case": name, "dim": cfg.dim, "variant": variant, "threads": threads, "t_start": round(t_sim0, 3),
           "particles": sim.n_particles, "h_over_dx": round(cfg.h / cfg.geometry.dx, 3), "steps": nsteps,
           "steps_per_sim_s": round(nsteps / (sim.time - t_sim0)), "wall_s": round(wall, 2),
           "M_particle_steps_per_s": round(rate / 1e6, 3), "median_M": round(median / 1e6, 3),
           "M_force_evals_per_s": round(evals * rate / 1e6, 3),
           "untimed_pct": round(100 * (wall - timed) / wall, 1), "stopped": failed}
    row.update({f"{k}_pct": round(100 * v / wall, 1) for k, v in phases.items()})
    return row


def main_case(args) -> None:
    from sphysics_rough import cli
    sets = cli.parse_overrides(args.set)
    rows = [bench_case(args.case, args.dim, v, th, args.steps, getattr(args, "from"), sets, args.label, args.chunks)
            for v in args.variants for th in args.threads]
    df = pd.DataFrame(rows)
    one = {(r.variant): r.M_particle_steps_per_s for r in df.itertuples() if r.threads == 1}
    df["speedup_vs_1_thread"] = [round(r.M_particle_steps_per_s / one[r.variant], 2) if r.variant in one else None
                                 for r in df.itertuples()]
    if "default" in set(df.variant):
        base = {r.threads: r.M_particle_steps_per_s for r in df.itertuples() if r.variant == "default"}
        df["vs_default"] = [round(r.M_particle_steps_per_s / base[r.threads], 2) for r in df.itertuples()]
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 50)
    phase_cols = [c for c in df.columns if c.endswith("_pct")]
    print(df.drop(columns=phase_cols).to_string(index=False))
    if phase_cols:
        print("\nshare of the step loop's wall time per phase [%]:")
    if phase_cols:
        print(df[["variant", "threads"] + phase_cols].to_string(index=False))
    if args.csv:
        df.to_csv(args.csv, index=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=None, help="a condition case (e.g. condition8): its own physics")
    ap.add_argument("--dim", type=int, default=None, help="with --case: the case's 3d preset")
    ap.add_argument("--from", default=None, metavar="RUN", help="with --case: start from RUN/checkpoint.h5")
    ap.add_argument("--variants", nargs="+", default=["default", "bare"], choices=sorted(VARIANTS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="with --case: an override")
    ap.add_argument("--csv", default=None, help="with --case: also write the table to this CSV file")
    ap.add_argument("--label", default="", help="with --case: a name for this build in the table")
    ap.add_argument("--chunks", type=int, default=5,
                    help="with --case: time the steps in this many chunks; the table gives the best and the median")
    ap.add_argument("--steps", type=int, default=300, help="timed steps per configuration")
    ap.add_argument("--dx", type=float, nargs="+", default=[0.03, 0.015])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-slip", action="store_true", help="with the no-slip wall velocity pass")
    ap.add_argument("--start", type=float, default=0.0, help="simulated time before timing starts [s]")
    args = ap.parse_args()
    if args.case is not None:
        main_case(args)
        return
    rows = [bench_one(dx, th, args.steps, args.no_slip, args.start) for dx in args.dx for th in args.threads]
    df = pd.DataFrame(rows)
    base = df[df.threads == 1].set_index("dx").particle_steps_per_s
    df["speedup_vs_1_thread"] = [round(r.particle_steps_per_s / base[r.dx], 2) for r in df.itertuples()]
    pd.set_option("display.width", 200)
    print(df.to_string(index=False))


if __name__ == "__main__":
    main()
