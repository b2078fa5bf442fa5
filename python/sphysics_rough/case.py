"""Command line: run a case from ``cases/``.

    python -m sphysics_rough.case --list
    python -m sphysics_rough.case dambreak --quick
    python -m sphysics_rough.case still_water --out runs/sw --set time.end_time=2.0
    python -m sphysics_rough.case condition8 [--preset accurate | --dim 3]
    python -m sphysics_rough.case condition8 --resume runs/condition8     # after a kill or Ctrl-C
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from . import checkpoint, export, io, plotting, uniform_flow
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


def load_case(name: str, quick: bool = False, overrides: dict | None = None, preset: str | None = None,
              dim: int | None = None) -> CaseConfig:
    """A case by name (from cases/) or by path to a TOML file, optionally its quick variant."""
    path = Path(name)
    if not (path.suffix == ".toml" and path.is_file()):
        cases = available_cases()
        if name not in cases:
            raise ValueError(f"unknown case {name!r}: available cases are {', '.join(cases)} "
                             f"(or give a path to a .toml file)")
        path = cases[name]
    cfg = CaseConfig.from_toml(path)
    if dim is not None and dim != cfg.dim:
        # a case offers another dimension through its preset of that name ("3d")
        key = f"{dim}d"
        if key not in cfg.presets:
            raise ValueError(f"dim = {dim} is not offered by case {cfg.name!r}: its presets are "
                             f"{', '.join(cfg.presets) or 'none'}")
        cfg = cfg.preset(key)
    if preset:
        cfg = cfg.preset(preset)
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


# measured throughput of the condition cases (SPS, corrected pressure, shifting, relaxation,
# probes) with 2 threads on this project's 2-vCPU machine kind, in particle force evaluations per
# second at the case's h / dx: 2D condition 8 at dx 5 mm 2.8 M (1.41 M particle-steps/s with the
# predictor-corrector's two evaluations per step, the README's main job end to end), 3D half width
# at dx 10 mm 0.48 M (docs/performance.md, 2026-12-15). The cost of an evaluation grows with the
# neighbours in the support, (h / dx)^dim.
EXPECTED_EVALUATION_RATE = {2: 2.8e6, 3: 0.48e6}
EXPECTED_RATE_H_OVER_DX = {2: 0.92 * math.sqrt(2), 3: 0.92 * math.sqrt(3)}
EVALUATIONS_PER_STEP = {"predictor_corrector": 2, "symplectic": 2, "verlet": 1}


def expected_cost(cfg: CaseConfig, n_particles: int, until: float | None = None) -> str:
    """A one-line estimate of steps and wall time to t = until (default: the case's end time),
    printed before a run starts."""
    gmax = max(abs(c) for c in cfg.gravity_vector)
    # the signal speed of the CFL limit is c + |u|, about 1.1 c0 with c0 chosen as 10 x the flow speed
    dt = cfg.time.cfl * min(cfg.h / (1.1 * cfg.c0), math.sqrt(cfg.h / max(gmax, 1e-9))) if cfg.time.variable_dt \
        else cfg.time.dt
    steps = (cfg.time.end_time if until is None else until) / dt
    rate = (EXPECTED_EVALUATION_RATE[cfg.dim] / EVALUATIONS_PER_STEP[cfg.time.integrator]
            * (EXPECTED_RATE_H_OVER_DX[cfg.dim] * cfg.geometry.dx / cfg.h) ** cfg.dim)
    wall = n_particles * steps / rate
    return (f"expected cost: {n_particles} particles x ~{steps:,.0f} steps (dt ~ {dt:.2g} s) = "
            f"{n_particles * steps / 1e6:,.0f} M particle-steps, ~{wall / 60:.1f} min on 2 cores")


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
    if cfg.geometry.type == "rough_channel" and len(diag) > 2:
        t_avg = 0.5 * float(diag.time.iloc[-1])
        profile = uniform_flow.mean_velocity_profile(run_dir, cfg, t_from=t_avg)
        io.atomic_text(run_dir / "velocity_profile.csv", profile.to_csv(index=False))
        out += plotting.plot_uniform_flow(profile, diag, cfg, run_dir / "velocity_profile", average_from=t_avg)
        summ = uniform_flow.summary(cfg, diag, average_from=t_avg)
        summ.update(particles=sim.n_particles, steps=sim.step, simulated_s=sim.time)
        io.atomic_text(run_dir / "summary.json", json.dumps(summ, indent=2) + "\n")
        steady = summ["steady_since_s"]
        print(f"uniform flow: U = {summ['bulk_u_sim']:.4f} m/s (measured {summ['bulk_u_measured']:g}, "
              f"error {100 * summ['bulk_u_error']:+.1f} %), u*_total = {summ['u_star_total']:.4f} m/s "
              f"(sqrt(ghS) = {summ['u_star_uniform']:.4f}, measured {summ['u_star_measured']:g}); "
              + (f"steady since t = {steady:g} s" if steady is not None else "not yet steady"))
    if sim.probes is not None and (run_dir / "probes.h5").is_file():
        from . import report
        sim.probes.close()   # the run is over: the report reads the finished file
        if report.has_enough_samples(run_dir):
            out += report.write_report(run_dir)
            print("instrument report: " + str(run_dir / "report.md"))
    return out


def _check_flags(ap: argparse.ArgumentParser, args) -> None:
    """The numeric flags' ranges, before anything runs (argparse exits with code 2)."""
    for flag, value, ok, rule in (
            ("--until", args.until, lambda v: math.isfinite(v) and v > 0, "a finite time > 0 [s]"),
            ("--output-every", args.output_every, lambda v: math.isfinite(v) and v > 0, "a finite interval > 0 [s]"),
            ("--threads", args.threads, lambda v: v >= 1, "an integer >= 1"),
            ("--checkpoint-every", args.checkpoint_every, lambda v: math.isfinite(v) and v >= 0,
             "a finite number of wall seconds >= 0 (0: at every output)")):
        if value is not None and not ok(value):
            ap.error(f"{flag} {value!r} is out of range: must be {rule}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sphysics_rough.case", description="Run an SPH case.")
    ap.add_argument("name", nargs="?", help="case name (see --list) or path to a case .toml")
    ap.add_argument("--list", action="store_true", help="list the available cases and exit")
    ap.add_argument("--quick", action="store_true", help="the coarse, short variant of the case")
    ap.add_argument("--preset", default=None, help="a named variant of the case (e.g. accurate)")
    ap.add_argument("--dim", type=int, default=None, choices=(2, 3), help="run the case's 2D or 3D variant")
    ap.add_argument("--out", type=Path, default=None, help="run folder (default runs/NAME[-quick])")
    ap.add_argument("--until", type=float, default=None, help="simulated end time [s]")
    ap.add_argument("--output-every", type=float, default=None, help="snapshot interval [s]")
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a case parameter, e.g. --set geometry.dx=0.02 (repeatable)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the outputs of an earlier run in the run folder (default: refuse)")
    ap.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                    help="continue the run in RUN_DIR from its last checkpoint (bitwise as if uninterrupted)")
    ap.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                    help="wall seconds between checkpoints (0: at every output; default time.checkpoint_every)")
    args = ap.parse_args(argv)
    _check_flags(ap, args)
    if args.resume is not None and args.name and not args.list:
        return _main_resume(ap, args)

    if args.list:
        for name, path in available_cases().items():
            cfg = CaseConfig.from_toml(path)
            print(f"{name:14s} {cfg.description}")
        return 0
    if not args.name:
        ap.error("a case name is required (or --list)")
    overrides = {}
    if args.checkpoint_every is not None:
        overrides["time.checkpoint_every"] = args.checkpoint_every
    for item in args.set:
        if "=" not in item:
            ap.error(f"--set expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        overrides[key.strip()] = _parse_value(value.strip())
    try:
        cfg = load_case(args.name, quick=args.quick, overrides=overrides, preset=args.preset, dim=args.dim)
        tag = "".join(f"-{t}" for t in (args.preset, f"{args.dim}d" if args.dim else None,
                                         "quick" if args.quick else None) if t)
        run_dir = args.out or Path("runs") / (cfg.name + tag)
        sim = Simulation(cfg, threads=args.threads)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    old = sorted((run_dir / "snapshots").glob("snap_*.h5")) if (run_dir / "snapshots").is_dir() else []
    if old and not args.overwrite:
        hint = (f", or continue it with --resume {run_dir}" if checkpoint.checkpoint_path(run_dir).is_file()
                else "")
        print(f"error: {run_dir} already holds {len(old)} snapshots of an earlier run: choose another "
              f"--out, or pass --overwrite to replace them{hint}", file=sys.stderr)
        return 2
    for p in old:
        p.unlink()
    if args.overwrite:
        checkpoint.checkpoint_path(run_dir).unlink(missing_ok=True)
    print(f"{cfg.name}: {sim.n_particles} particles ({sim.initial.n_fluid} fluid), dim {cfg.dim}, "
          f"dx = {cfg.geometry.dx:g} m, h = {cfg.h:.4g} m, c0 = {cfg.c0:.3g} m/s -> {run_dir}")
    print(expected_cost(cfg, sim.n_particles, args.until))
    return _run_and_report(cfg, sim, run_dir, args, until=args.until, output_every=args.output_every,
                           resume_hint=f"{args.name} --resume {run_dir}")


def _main_resume(ap: argparse.ArgumentParser, args) -> int:
    """--resume RUN_DIR: the stored case continues from its checkpoint; it cannot be changed."""
    changed = [flag for flag, given in (("--quick", args.quick), ("--preset", args.preset), ("--dim", args.dim),
                                        ("--set", args.set), ("--out", args.out), ("--overwrite", args.overwrite))
               if given]
    if changed:
        ap.error(f"{', '.join(changed)} cannot be used with --resume: a resumed run continues the case "
                 f"stored in its checkpoint (only --until, --output-every, --threads, --checkpoint-every, "
                 f"--no-progress apply)")
    run_dir = args.resume
    overrides = {} if args.checkpoint_every is None else {"time.checkpoint_every": args.checkpoint_every}
    try:
        expected = load_case(args.name).name
        # a finished run is reported before anything in its folder is touched
        ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(run_dir))
        checkpoint.check_case_name(ckpt, expected, run_dir)
        attrs = ckpt["attrs"]
        t_ckpt, until = float(attrs["time"]), float(attrs["until"]) if args.until is None else args.until
        if not math.isfinite(until):
            raise ValueError(f"--until {until!r} is out of range: must be a finite time > {t_ckpt:g} s")
        if until <= t_ckpt * (1 + 1e-12):
            print(f"{run_dir}: the run is complete at t = {t_ckpt:g} s (until = {until:g} s); "
                  f"give --until T with T > {t_ckpt:g} to extend it")
            return 0
        sim, schedule = checkpoint.resume(run_dir, threads=args.threads, overrides=overrides, ckpt=ckpt)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cfg = sim.config
    output_every = schedule.output_every if args.output_every is None else args.output_every
    print(f"{cfg.name}: resuming {run_dir} at t = {sim.time:.6g} s, step {sim.step} "
          f"({sim.n_particles} particles) -> until t = {until:g} s")
    return _run_and_report(cfg, sim, run_dir, args, until=until, output_every=output_every,
                           resume_hint=f"{args.name} --resume {run_dir}")


def _run_and_report(cfg: CaseConfig, sim: Simulation, run_dir: Path, args, *, until, output_every,
                    resume_hint: str) -> int:
    t0 = time.perf_counter()
    step0 = sim.step
    status = 0
    try:
        sim.run(until=until, output_every=output_every, output_dir=run_dir,
                progress=not args.no_progress, handle_signals=True)
    except SimulationError as exc:
        print(f"run stopped: {exc}\n(outputs written so far are in {run_dir})", file=sys.stderr)
        status = 1
    except checkpoint.RunInterrupted as exc:
        print(f"run interrupted: {exc}\nresume with: python -m sphysics_rough.case {resume_hint}",
              file=sys.stderr)
        return checkpoint.exit_code(exc.signum)
    wall = time.perf_counter() - t0
    figures = make_figures(cfg, run_dir, sim)
    snaps = io.list_snapshots(run_dir)
    rate = sim.n_particles * (sim.step - step0) / wall if wall > 0 else 0.0
    print(f"done: t = {sim.time:.4f} s, {sim.step} steps, wall {wall:.1f} s, "
          f"{rate / 1e6:.2f} M particle-steps/s, {len(snaps)} snapshots")
    print("results: " + str(run_dir / "diagnostics.h5") + ", " + str(run_dir / "snapshots"))
    print("figures: " + ", ".join(str(p) for p in figures if p.suffix == ".png"))
    if len(snaps):
        print(f"ParaView/VisIt: {export.write_xdmf(run_dir)} (XDMF reader)")
    return status


if __name__ == "__main__":
    sys.exit(main())
