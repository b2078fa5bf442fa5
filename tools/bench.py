"""Benchmark: the dam break with upstream SPHysics Case1 options, particle-steps per second.

Options as upstream Case1 (Wendland, predictor-corrector, artificial viscosity 0.3, dynamic
boundaries, body-centred lattice, h = 0.92 sqrt(2) dx, c0 = 10 sqrt(g 2 m)) with a fixed
dt = 1e-4 s, at dx = 0.03 and 0.015 m, with 1 and 2 OpenMP threads, every configuration in
this one process so the numbers compare. Baseline: upstream SPHysics 2D v2.2 measured on this
machine kind (shared/reference/sphysics2d/README.md: 586 k and 507 k particle-steps/s on one
core at dx = 0.03 and 0.015, Case1 with MLS filter and variable dt).

usage: python tools/bench.py [--steps N] [--dx 0.03 0.015] [--threads 1 2] [--no-slip] [--start T]

--start T times the steps after T seconds of simulated collapse (moving water, frequent
neighbour-list rebuilds) instead of from rest.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

import sphysics_rough as sr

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="timed steps per configuration")
    ap.add_argument("--dx", type=float, nargs="+", default=[0.03, 0.015])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-slip", action="store_true", help="with the no-slip wall velocity pass")
    ap.add_argument("--start", type=float, default=0.0, help="simulated time before timing starts [s]")
    args = ap.parse_args()
    rows = [bench_one(dx, th, args.steps, args.no_slip, args.start) for dx in args.dx for th in args.threads]
    df = pd.DataFrame(rows)
    base = df[df.threads == 1].set_index("dx").particle_steps_per_s
    df["speedup_vs_1_thread"] = [round(r.particle_steps_per_s / base[r.dx], 2) for r in df.itertuples()]
    pd.set_option("display.width", 200)
    print(df.to_string(index=False))


if __name__ == "__main__":
    main()
