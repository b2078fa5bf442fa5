"""Helpers of the regression suite: the reference data (data/, made by
tools/make_regression_data.py) and runs of its configurations with the sphysics-2.2 profile."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from sphysics_rough import legacy
from sphysics_rough.legacy.compare import upstream_state

DATA = Path(__file__).resolve().parent / "data"


def reference(cfg: str) -> np.lib.npyio.NpzFile:
    return np.load(DATA / cfg / "reference.npz")


def ref_snapshot(cfg: str, step: int) -> dict[str, np.ndarray]:
    r = reference(cfg)
    return {k: r[f"s{step}_{k}"] for k in ("x", "z", "u", "w", "rho")}


class Runner:
    """One upstream configuration run here with the sphysics-2.2 profile, advanced
    monotonically; the state is recorded at every step the reference data holds."""

    def __init__(self, cfg: str, core_options: dict | None = None, float32_verlet_positions: bool = False,
                 float32_symplectic_density: bool = False) -> None:
        self.cfg = cfg
        self.float32_verlet_positions = float32_verlet_positions
        self.float32_symplectic_density = float32_symplectic_density
        self.case = legacy.read_case(DATA / cfg)
        self.core_options = dict(core_options or {})
        self.steps = sorted({int(k[1:].split("_")[0]) for k in reference(cfg).files if k.startswith("s")})
        self._start()

    def _start(self) -> None:
        from sphysics_rough.core.simulation import Simulation
        cfg = legacy.case_config(self.case)
        opts = {"h": float(self.case.params["h"]), **self.core_options}
        self.sim = Simulation(cfg, threads=1, particles=legacy.particle_set(self.case), core_options=opts)
        self.states: dict[int, dict] = {}

    @property
    def nb(self) -> int:
        return self.case.nb

    def state(self, step: int) -> dict[str, np.ndarray]:
        if step not in self.states:
            if self.sim.step > step:
                self._start()
            for target in [s for s in self.steps if self.sim.step < s <= step] + [step]:
                if self.float32_verlet_positions:
                    while self.sim.step < target:
                        verlet_step_float32_positions(self.sim)
                elif self.float32_symplectic_density:
                    while self.sim.step < target:
                        symplectic_step_float32_density(self.sim)
                elif self.sim.step < target:
                    self.sim._core.advance(1e30, target - self.sim.step)
                self.states[target] = upstream_state(self.sim)
        return self.states[step]


def verlet_step_float32_positions(sim) -> None:
    """One Verlet step whose fluid position update is redone as upstream's float32 code
    evaluates it, x = fl32(fl32(x + fl32(xdot dt)) + fl32(a fl32(dt^2/2))). With x in
    [1, 2) m half an ulp is 6e-8 m, more than dt^2/2 g = 4.9e-8 m: float32 drops the
    acceleration term of a falling particle, about 1e-3 of its displacement per step.
    A test device (docs/upstream-differences.md), not a solver option."""
    core = sim._core
    f32 = np.float32
    dt = f32(sim.config.time.dt)
    half_dt2 = f32(f32(0.5) * dt * dt)
    prev = np.empty_like(core.view("pos"))
    prev[:, core.view("id")] = core.view("pos")
    core.advance(1e30, 1)
    ids, fluid = core.view("id"), core.view("kind") == 0
    # after a Verlet step vel_start holds the velocity the step started from
    xdot = (core.view("vel_start") + sim.config.physics.xsph_eps * core.view("xsph")).astype(f32)
    new = (prev[:, ids].astype(f32) + (xdot * dt).astype(f32)).astype(f32) + (core.view("acc").astype(f32) * half_dt2)
    core.view("pos")[:, fluid] = new.astype(f32)[:, fluid]


def symplectic_step_float32_density(sim) -> None:
    """One symplectic step whose fluid density update is redone in float32 as upstream's
    code evaluates it, rho = fl32(fl32(rho0 (2 - e)) / (2 + e)), e = fl32(eps dt), with eps
    recovered from the float64 update; then the equation of state. 2 - e with e ~ 1e-6 keeps
    only float32's ulp of 2 (2.4e-7): ~1e-4 kg/m3 per step. A test device, not a solver option."""
    core = sim._core
    f32 = np.float32
    dt = f32(sim.config.time.dt)
    core.advance(1e30, 1)
    r0, r = core.view("rho_start"), core.view("rho")
    eps = (2.0 / float(dt)) * (r0 - r) / (r0 + r)
    e = (eps.astype(f32) * dt).astype(f32)
    new = ((r0.astype(f32) * (f32(2) - e)).astype(f32) / (f32(2) + e)).astype(f32)
    fluid = core.view("kind") == 0
    r[fluid] = new[fluid]
    o = core.options
    x = r / o.rho0
    core.view("press")[...] = o.c0 * o.c0 * o.rho0 / 7.0 * (x ** 7 - 1.0)
    core.view("sound")[...] = o.c0 * x ** 3
    core.view("p_over_rho2")[...] = core.view("press") / (r * r)


_RUNNERS: dict[tuple, Runner] = {}


def runner(cfg: str, float32_verlet_positions: bool = False, float32_symplectic_density: bool = False,
           **core_options) -> Runner:
    key = (cfg, float32_verlet_positions, float32_symplectic_density, tuple(sorted(core_options.items())))
    if key not in _RUNNERS:
        _RUNNERS[key] = Runner(cfg, core_options, float32_verlet_positions, float32_symplectic_density)
    return _RUNNERS[key]
