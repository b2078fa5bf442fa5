"""Benchmark in 3D against 2D: particle-steps per second of a 3D dam break (~20 k particles)
and a 3D periodic open channel with side walls (~100 k particles), with 1 and 2 threads,
beside the same scenes in 2D, and the cost ratio 3D/2D per particle-step. All in one process.

Options as the dam-break benchmark (Wendland, predictor-corrector, artificial viscosity 0.3,
dynamic boundaries with the no-slip pass, fixed dt), timed after a short warm-up.

usage: python tools/bench3d.py [--steps N] [--threads 1 2] [--quick]
"""
from __future__ import annotations

import argparse
import time

import pandas as pd

import sphysics_rough as sr


def dambreak(dim: int, dx: float) -> sr.CaseConfig:
    geometry = {"type": "dambreak", "dx": dx, "length": 1.6, "height": 0.6, "fill_depth": 0.5,
                "column_length": 0.5, "boundary_layers": 3}
    if dim == 3:
        geometry.update(width=0.4, column_width=0.4)
    return sr.CaseConfig.from_dict({
        "name": f"dambreak{dim}d", "dim": dim, "geometry": geometry,
        "physics": {"alpha": 0.3}, "time": {"dt": 5e-5, "end_time": 10.0, "output_every": 1.0}})


def channel(dim: int, dx: float) -> sr.CaseConfig:
    geometry = {"type": "periodic_channel", "dx": dx, "length": 0.4, "fill_depth": 0.1, "boundary_layers": 3}
    if dim == 3:
        geometry.update(width=0.3)
    return sr.CaseConfig.from_dict({
        "name": f"channel{dim}d", "dim": dim, "geometry": geometry,
        "physics": {"alpha": 0.1, "slope": 0.002}, "time": {"dt": 5e-5, "end_time": 10.0, "output_every": 1.0}})


def measure(cfg: sr.CaseConfig, threads: int, steps: int) -> dict:
    sim = sr.Simulation(cfg, threads=threads)
    dt = cfg.time.dt
    sim.run(until=5 * dt, output_every=5 * dt, progress=False)   # warm-up, first list build
    t0, s0 = time.perf_counter(), sim.step
    sim.run(until=sim.time + steps * dt, output_every=steps * dt, progress=False)
    wall = time.perf_counter() - t0
    rate = sim.n_particles * (sim.step - s0) / wall
    return {"case": cfg.name, "dx": cfg.geometry.dx, "threads": threads, "particles": sim.n_particles,
            "fluid": sim.initial.n_fluid, "steps": sim.step - s0, "wall_s": round(wall, 2),
            "particle_steps_per_s": round(rate), "us_per_particle_step": round(1e6 / rate, 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--quick", action="store_true", help="coarser scenes (about 8x fewer particles)")
    args = ap.parse_args()
    f = 2.0 if args.quick else 1.0
    scenes = [(dambreak(3, 0.025 * f), dambreak(2, 0.025 * f)), (channel(3, 0.005 * f), channel(2, 0.005 * f))]
    rows = []
    for c3, c2 in scenes:
        for th in args.threads:
            r3, r2 = measure(c3, th, args.steps), measure(c2, th, args.steps * 4)
            r3["cost_3d_over_2d_per_particle_step"] = round(r2["particle_steps_per_s"] / r3["particle_steps_per_s"], 2)
            rows += [r3, r2]
    pd.set_option("display.width", 220)
    print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
