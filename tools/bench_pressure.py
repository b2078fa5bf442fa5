"""Benchmark: the cost of the condition cases' numerical choices, side by side in one process.

Condition 8 in 2D (drag bed, modified SPS) for a fixed number of steps at a fixed dt, once per
variant, one thread: upstream's symmetric pressure term without shifting (the old default), the
gradient-corrected difference alone, then with particle shifting A = 4, delta-SPH 0.1, the SPS in
eddy-viscosity form and the density relaxation (the current default). Reports particle-steps per
second and the ratio to the first row.

usage: python tools/bench_pressure.py [--dx 0.005] [--steps 2000] [--threads 1]
"""
from __future__ import annotations

import argparse
import time
import warnings

import pandas as pd

from sphysics_rough.case import load_case
from sphysics_rough.core.simulation import Simulation

_OLD = {"physics.sps_form": "stress", "physics.density_relaxation": 0.0}
VARIANTS = {
    "symmetric, no shifting": {**_OLD, "physics.pressure_gradient": "symmetric", "physics.shifting": 0.0,
                               "physics.density_diffusion": 0.0},
    "corrected difference": {**_OLD, "physics.pressure_gradient": "corrected_difference", "physics.shifting": 0.0,
                             "physics.density_diffusion": 0.0},
    "+ shifting A = 4": {**_OLD, "physics.pressure_gradient": "corrected_difference", "physics.shifting": 4.0,
                         "physics.density_diffusion": 0.0},
    "+ delta-SPH 0.1": {**_OLD, "physics.pressure_gradient": "corrected_difference", "physics.shifting": 4.0,
                        "physics.density_diffusion": 0.1},
    "+ SPS eddy-viscosity form": {**_OLD, "physics.pressure_gradient": "corrected_difference",
                                  "physics.shifting": 4.0, "physics.density_diffusion": 0.1,
                                  "physics.sps_form": "eddy_viscosity"},
    "+ density relaxation 0.5 s (default)": {"physics.pressure_gradient": "corrected_difference",
                                             "physics.shifting": 4.0, "physics.density_diffusion": 0.1,
                                             "physics.sps_form": "eddy_viscosity",
                                             "physics.density_relaxation": 0.5},
}


def bench_one(overrides: dict, dx: float, steps: int, threads: int) -> dict:
    dt = 1.0e-4
    cfg = load_case("condition8", overrides={**overrides, "geometry.dx": dx, "time.variable_dt": False,
                                             "time.dt": dt, "probes.velocity": [], "probes.wave": []})
    sim = Simulation(cfg, threads=threads)
    sim.run(until=20 * dt, output_every=20 * dt, progress=False)   # warm-up
    t0, s0 = time.perf_counter(), sim.step
    sim.run(until=sim.time + steps * dt, output_every=steps * dt, progress=False)
    wall = time.perf_counter() - t0
    return {"particles": sim.n_particles, "steps": sim.step - s0, "wall_s": wall,
            "M_particle_steps_per_s": sim.n_particles * (sim.step - s0) / wall / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.005)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the difference form without shifting warns (short run)
        for name, over in VARIANTS.items():
            rows.append({"variant": name, **bench_one(over, a.dx, a.steps, a.threads)})
    df = pd.DataFrame(rows)
    df["ratio"] = df.M_particle_steps_per_s / df.M_particle_steps_per_s.iloc[0]
    print(f"condition 8, 2D, dx = {a.dx} m, {a.steps} steps, {a.threads} thread(s)")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
