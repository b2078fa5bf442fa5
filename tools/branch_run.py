"""A variant of a developed run, started from its checkpoint: the same particles, other physics.

usage: python tools/branch_run.py RUN --out OUT --for SECONDS [--set KEY=VALUE ...] [--threads N]

Reads RUN/checkpoint.h5 (a run that has reached its developed flow), applies the --set overrides
to the case stored there (physics, time and bed parameters; the geometry must stay, so the
particle set matches), restores the particle state and runs SECONDS of simulated time into OUT
(a run folder like any other: snapshots, diagnostics, probes, checkpoint, --resume works).
Compare the branches over the same window with tools/compare_runs.py. `--set flow.realisation=K`
(K >= 1) makes the branch member K of a round-off ensemble: the restored fluid velocities get member
K's 1e-9 m/s perturbation (in particle-id order), so branches K = 1, 2, ... of one state are
realisations of the same developed flow (docs/ensembles.md). A branch without --set is
the control: it continues the run with a freshly built neighbour list and measures how much of a
difference the branching itself makes. Spares the spin-up (tens of seconds of flow) when only the
model of a developed flow changes, as in a sensitivity study.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sphysics_rough as sr
from sphysics_rough import cli
from sphysics_rough.core import checkpoint
from sphysics_rough.model import geometry


def perturb_member(arrays: dict, member: int) -> None:
    """Adds ensemble member ``member``'s velocity perturbation to the fluid of checkpoint arrays
    (core order; the noise is laid out in particle-id order, so it does not depend on the sort)."""
    fluid = np.flatnonzero(arrays["kind"] == geometry.FLUID)
    fluid = fluid[np.argsort(arrays["id"][fluid], kind="stable")]
    arrays["vel"][:, fluid] += geometry.realisation_noise(member, len(fluid), arrays["vel"].shape[0]).T


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a run folder with a checkpoint of the developed flow")
    ap.add_argument("--out", type=Path, required=True, help="the branch's run folder (new)")
    ap.add_argument("--for", dest="duration", type=float, required=True, help="simulated seconds to run")
    ap.add_argument("--threads", type=int, default=None)
    cli.add_set_option(ap)
    args = ap.parse_args(argv)
    try:
        overrides = cli.parse_overrides(args.set or [])
        bad = sorted(k for k in overrides if k.split(".")[0] in ("geometry", "dim") or k == "dim")
        if bad:
            raise ValueError(f"{', '.join(bad)}: a branch keeps the run's geometry (its particles)")
        ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(args.run))
        cfg = checkpoint.config_of(ckpt).with_overrides(overrides)
        if args.out.exists() and any(args.out.iterdir()):
            raise ValueError(f"--out {args.out} is not empty: choose a new folder")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    member = int(overrides.get("flow.realisation", 0))
    if member > 0:
        perturb_member(ckpt["arrays"], member)
    sim = sr.Simulation(cfg, threads=args.threads)
    sim.restore_core(ckpt["arrays"], ckpt["attrs"])   # (a fresh neighbour list; no outputs of RUN carried over)
    if sim.probes is not None and ckpt.get("probes") is not None:
        sim.probes.restore_state(ckpt["probes"], int(ckpt["attrs"]["step"]))
    t0 = sim.time
    print(f"branch of {args.run} at t = {t0:g} s ({', '.join(f'{k} = {v!r}' for k, v in overrides.items()) or 'control'})"
          f" -> {args.out}, until t = {t0 + args.duration:g} s", flush=True)
    sim.run(until=t0 + args.duration, output_every=cfg.time.output_every, output_dir=args.out, progress=False,
            handle_signals=True)
    print(f"done: t = {sim.time:g} s, step {sim.step}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
