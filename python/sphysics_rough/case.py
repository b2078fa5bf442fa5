"""Command line: run a case from ``cases/``.

    python -m sphysics_rough.case --list
    python -m sphysics_rough.case dambreak --quick
    python -m sphysics_rough.case still_water --out runs/sw --set time.end_time=2.0
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import io, plotting
from ._binding import SimulationError
from .config import CaseConfig
from .simulation import Simulation


def cases_dir() -> Path:
    """The folder of packaged cases (installed beside the package, or the checkout's cases/)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "cases", here.parents[1] / "cases"):
        if candidate.is_dir() and any(candidate.glob("*.toml")):
            return candidate
    raise FileNotFoundError(f"no cases folder found next to {here}")


def available_cases() -> dict[str, Path]:
    return {p.stem: p for p in sorted(cases_dir().glob("*.toml"))}


def load_case(name: str, quick: bool = False, overrides: dict | None = None) -> CaseConfig:
    """A case by name (from cases/) or by path to a TOML file, optionally its quick variant."""
    path = Path(name)
    if not (path.suffix == ".toml" and path.is_file()):
        cases = available_cases()
        if name not in cases:
            raise ValueError(f"unknown case {name!r}: available cases are {', '.join(cases)} "
                             f"(or give a path to a .toml file)")
        path = cases[name]
    cfg = CaseConfig.from_toml(path)
    if quick:
        cfg = cfg.quick_variant()
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return cfg


def _parse_value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    if text.startswith("[") and text.endswith("]"):
        return [_parse_value(t.strip()) for t in text[1:-1].split(",") if t.strip()]
    return text


def make_figures(cfg: CaseConfig, run_dir: Path, sim: Simulation) -> list[Path]:
    """The standard figures of a run: last snapshot, diagnostics and, for a dam break, the front."""
    diag = sim.diagnostics()
    out = []
    out += plotting.plot_snapshot(sim.particles(), run_dir / "snapshot_final", title=f"{cfg.name}: "
                                  f"t = {sim.time:.3f} s")
    out += plotting.plot_diagnostics(diag, run_dir / "diagnostics", title=cfg.name)
    if cfg.geometry.type == "dambreak":
        g = cfg.geometry
        out += plotting.plot_dambreak_front(diag, g.column_length, g.fill_depth, g.length, run_dir / "front")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphysics_rough.case", description="Run an SPH case.")
    ap.add_argument("name", nargs="?", help="case name (see --list) or path to a case .toml")
    ap.add_argument("--list", action="store_true", help="list the available cases and exit")
    ap.add_argument("--quick", action="store_true", help="the coarse, short variant of the case")
    ap.add_argument("--out", type=Path, default=None, help="run folder (default runs/NAME[-quick])")
    ap.add_argument("--until", type=float, default=None, help="simulated end time [s]")
    ap.add_argument("--output-every", type=float, default=None, help="snapshot interval [s]")
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a case parameter, e.g. --set geometry.dx=0.02 (repeatable)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    if args.list:
        for name, path in available_cases().items():
            cfg = CaseConfig.from_toml(path)
            print(f"{name:14s} {cfg.description}")
        return 0
    if not args.name:
        ap.error("a case name is required (or --list)")
    overrides = {}
    for item in args.set:
        if "=" not in item:
            ap.error(f"--set expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        overrides[key.strip()] = _parse_value(value.strip())
    try:
        cfg = load_case(args.name, quick=args.quick, overrides=overrides)
        run_dir = args.out or Path("runs") / (cfg.name + ("-quick" if args.quick else ""))
        sim = Simulation(cfg, threads=args.threads)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{cfg.name}: {sim.n_particles} particles ({sim.initial.n_fluid} fluid), dim {cfg.dim}, "
          f"dx = {cfg.geometry.dx:g} m, h = {cfg.h:.4g} m, c0 = {cfg.c0:.3g} m/s -> {run_dir}")
    t0 = time.perf_counter()
    status = 0
    try:
        sim.run(until=args.until, output_every=args.output_every, output_dir=run_dir,
                progress=not args.no_progress)
    except SimulationError as exc:
        print(f"run stopped: {exc}\n(outputs written so far are in {run_dir})", file=sys.stderr)
        status = 1
    wall = time.perf_counter() - t0
    figures = make_figures(cfg, run_dir, sim)
    snaps = io.list_snapshots(run_dir)
    rate = sim.n_particles * sim.step / wall if wall > 0 else 0.0
    print(f"done: t = {sim.time:.4f} s, {sim.step} steps, wall {wall:.1f} s, "
          f"{rate / 1e6:.2f} M particle-steps/s, {len(snaps)} snapshots")
    print("results: " + str(run_dir / "diagnostics.h5") + ", " + str(run_dir / "snapshots"))
    print("figures: " + ", ".join(str(p) for p in figures if p.suffix == ".png"))
    return status


if __name__ == "__main__":
    sys.exit(main())
