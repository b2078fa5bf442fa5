"""Command line: run a case from ``cases/``.

    python -m sphysics_rough.case --list
    python -m sphysics_rough.case dambreak --quick
    python -m sphysics_rough.case still_water --out runs/sw --set time.end_time=2.0
    python -m sphysics_rough.case condition8 [--preset accurate | --dim 3]
    python -m sphysics_rough.case condition8 --resume runs/condition8     # after a kill or Ctrl-C
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import shlex
import sys
import time
from pathlib import Path

from .core import checkpoint, export, io, probes, resources
from .core.ranks import launched_ranks
from . import cli, extras, run_log
from .instruments import plotting, uniform_flow
from .core._binding import SimulationError
from .model.cases import available_cases, cases_dir, load_case  # noqa: F401  (the runner's API)
from .model import warmstart
from .model.config import CaseConfig
from .core.simulation import Simulation, resume


# measured throughput of the condition cases (SPS, corrected pressure, shifting, relaxation,
# probes, outputs) with 2 threads on this project's 2-vCPU machine kind, in particle force
# evaluations per second at the case's h / dx, end to end: 2D condition 8 at dx 5 mm 2.3 M (the
# README's main job, synchronised Verlet, one evaluation per step), 3D half width at dx 10 mm
# 0.42 M (docs/performance.md, 2026-12-16). The cost of an evaluation grows with the neighbours
# in the support, (h / dx)^dim.
EXPECTED_EVALUATION_RATE = {2: 2.3e6, 3: 0.42e6}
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
    t_avg = 0.5 * float(diag.time.iloc[-1])   # one averaging window for the summary and the report
    if cfg.geometry.type == "rough_channel" and len(diag) > 2:
        profile = uniform_flow.mean_velocity_profile(run_dir, cfg, t_from=t_avg)
        io.atomic_text(run_dir / "velocity_profile.csv", profile.to_csv(index=False))
        out += plotting.plot_uniform_flow(profile, diag, cfg, run_dir / "velocity_profile", average_from=t_avg)
        summ = uniform_flow.summary(cfg, diag, average_from=t_avg)
        summ.update(particles=sim.n_particles, steps=sim.step, simulated_s=sim.time)
        state = warmstart.resolve(cfg.flow.warm_start, cfg.name, cfg.dim, cfg.geometry.dx)
        if state is not None:   # the state the run started from
            info = warmstart.read_info(state)
            summ["warm_start"] = {k: info.get(k) for k in ("description", "time", "version", "commit", "made_by")}
        io.write_json(run_dir / "summary.json", summ)
        print(f"uniform flow: U = {summ['bulk_u_sim']:.4f} m/s (Table 3.1 U {summ['bulk_u_measured']:g}, "
              f"error {100 * summ['bulk_u_error']:+.1f} %; its Q/(B h) {summ['q_over_bh_measured']:.3g}), "
              f"u*_total = {summ['u_star_total']:.4f} m/s (sqrt(ghS) = {summ['u_star_uniform']:.4f}, "
              f"measured {summ['u_star_measured']:g}); {summ['verdict']}")
        line = ensemble_line(cfg, sim.time)
        if line:
            print(line)
    if sim.probes is not None and (run_dir / "probes.h5").is_file():
        from .instruments import report
        sim.probes.close()   # the run is over: the report reads the finished file
        if report.has_enough_samples(run_dir):
            data_from = float(report.read_probes(run_dir).time[0])
            out += report.write_report(run_dir, t_from=max(t_avg, data_from))
            print("instrument report: " + str(run_dir / "report.md"))
    return out


def ensemble_line(cfg: CaseConfig, t_end: float) -> str:
    """The model's ensemble of this very configuration (data/model_ensembles.csv, same sweep hash and
    run length), to print beside one run's answer: one run is one realisation of a chaotic flow."""
    from .instruments import reference
    from .studies.sweep import config_hash
    table = reference.model_ensembles()
    same = {"flow.realisation": 0}
    hashes = {config_hash(cfg.with_overrides(same))}
    if cfg.flow.warm_start == warmstart.AUTO and warmstart.resolve(cfg.flow.warm_start, cfg.name, cfg.dim,
                                                                    cfg.geometry.dx) is not None:
        # 'auto' that found the state is the library's run: a sweep may have recorded either spelling
        hashes.add(config_hash(cfg.with_overrides({**same, "flow.warm_start": warmstart.LIBRARY})))
    row = table[table.config_hash.isin(hashes) & (abs(table.until - t_end) < 0.01 * max(t_end, 1.0))]
    if row.empty:
        return ""
    r = row.iloc[0]
    return (f"the model's ensemble of this configuration ({int(r.members)} round-off members, {r.doc}): "
            f"U = {r.u_mean:.4f} +- {r.u_sd:.4f} m/s ({100 * r.u_error_mean:+.1f} % +- {100 * r.u_error_sd:.1f} % "
            f"of Table 3.1); this run is one of its realisations")


def _check_run_dir(run_dir: Path) -> None:
    """--out must be a folder this user can write (or one that can be created)."""
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"--out {run_dir} is a file, not a folder: choose a folder for the run")
    probe = run_dir
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"--out {run_dir}: {probe} is not writable by this user: choose another folder")


def case_list() -> str:
    """The packaged cases, one line each: name, dims, presets, description."""
    lines = [f"{'case':14s} {'dims':5s} {'presets (--preset)':26s} description"]
    for name, path in available_cases().items():
        cfg = CaseConfig.from_toml(path)
        dims = sorted({cfg.dim} | {int(t["dim"]) for t in cfg.presets.values() if isinstance(t, dict) and "dim" in t})
        presets = ", ".join(cfg.presets) + (" (and --quick)" if cfg.quick else "")
        lines.append(f"{name:14s} {','.join(map(str, dims)):5s} {presets or '-':26s} {cfg.description}")
    return "\n".join(lines)


def _check_flags(ap: argparse.ArgumentParser, args) -> None:
    """The numeric flags' ranges, before anything runs (argparse exits with code 2)."""
    for flag, value, ok, rule in (
            ("--until", args.until, lambda v: math.isfinite(v) and v > 0, "a finite time > 0 [s]"),
            ("--output-every", args.output_every, lambda v: math.isfinite(v) and v > 0, "a finite interval > 0 [s]"),
            ("--threads", args.threads, lambda v: 1 <= v <= resources.OVERSUBSCRIPTION_LIMIT * resources.usable_cores(),
             resources.threads_rule()),
            ("--checkpoint-every", args.checkpoint_every, lambda v: math.isfinite(v) and v >= 0,
             "a finite number of wall seconds >= 0 (0: at every output)")):
        if value is not None and not ok(value):
            ap.error(f"{flag} {value!r} is out of range: must be {rule}")


class _Ranks:
    """A run launched on several ranks (mpirun -n N python -m sphysics_rough.case ...): every
    rank builds the same case; rank 0 does what a one-process run does (checks, messages, the
    run folder, figures) and tells the others whether the run starts (`go`); they follow it
    through the run silently (sphysics_rough.core.simulation: rank 0 writes the files)."""

    def __init__(self) -> None:
        from mpi4py import MPI
        self.comm = MPI.COMM_WORLD
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        self.told = False
        self.started = False    # the decomposed run began (its collectives are under way)
        self.finished = False   # ... and ended the same way on every rank

    def go(self, started: bool) -> bool:
        """Rank 0's decision, on every rank (once)."""
        if self.told:
            return started
        self.told = True
        self.started = bool(self.comm.bcast(started, root=0))
        return self.started

    def abort_if_stranded(self) -> None:
        """A rank leaving a started run early (an internal error, a failed write on rank 0) would
        leave the others waiting in a collective: stop them all."""
        if self.started and not self.finished:
            sys.stdout.flush()
            sys.stderr.flush()
            self.comm.Abort(1)


_RANKS: _Ranks | None = None


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """The command line; an unexpected internal error is one line (exit code 1) unless --debug
    or SPHYSICS_ROUGH_DEBUG=1 asks for its traceback. Under mpirun (or srun) with several ranks
    the run is split over them (docs/parallel.md). ``parser``: the subparser of ``sphysics-rough
    run`` to fill (its usage lines say so), else the module's own (python -m sphysics_rough.case)."""
    as_program = argv is None
    try:
        return _main_on_ranks(sys.argv[1:] if argv is None else list(argv), build_parser(parser))
    finally:
        cli.ignore_interrupts_at_exit(as_program)


def _main_on_ranks(argv: list[str], ap: argparse.ArgumentParser) -> int:
    global _RANKS
    debug = "--debug" in argv or os.environ.get("SPHYSICS_ROUGH_DEBUG", "") not in ("", "0")
    if launched_ranks() > 1 and _RANKS is None:
        try:
            _RANKS = _Ranks()
        except ImportError:
            print(f"error: {extras.message('mpi', 'a run launched on several ranks', ['mpi4py'])}", file=sys.stderr)
            return 2
        if _RANKS.rank != 0:   # the other ranks: no messages, no files of their own
            sys.stdout = open(os.devnull, "w")
        try:
            status = _main_on_ranks(argv, ap)
        except BaseException:
            # an error on one rank must not leave the others waiting in a collective
            if not _RANKS.told:
                _RANKS.go(False)
            _RANKS.abort_if_stranded()
            raise
        if not _RANKS.told:
            _RANKS.go(False)
        _RANKS.abort_if_stranded()
        return status
    try:
        return _main([a for a in argv if a != "--debug"], ap)
    except KeyboardInterrupt:
        # Ctrl-C outside the run (while the case is built, or during the export after it): the run's
        # own handling (a checkpoint at a step boundary) starts with its first file
        print("interrupted outside the run (Ctrl-C while the case was built or its outputs exported): no run "
              "file was being written", file=sys.stderr)
        return 128 + 2
    except Exception as exc:   # (SystemExit passes)
        if debug:
            raise
        hint = extras.hint_for(exc)
        if hint:   # an optional extra's module missing: the pip install, not a bug
            print(f"error: {hint}", file=sys.stderr)
            return 2
        print(f"internal error: {type(exc).__name__}: {exc}\n(this is a bug, not your input: please report it "
              f"with the traceback that --debug prints)", file=sys.stderr)
        return 1


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The case runner's command line (``ap``: the subparser of ``sphysics-rough run`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.case", "Run an SPH case: a packaged one by name (see --list) or a "
                    "case .toml; continue a stopped or finished run with --resume RUN_DIR.")
    cli.add_version(ap)
    ap.add_argument("--debug", action="store_true", help="print the traceback of an internal error")
    ap.add_argument("name", nargs="?", help="case name (see --list) or path to a case .toml")
    ap.add_argument("--list", action="store_true", help="list the available cases, their presets and dims, and exit")
    cli.add_variant_options(ap)
    ap.add_argument("--out", type=Path, default=None, help="run folder (default runs/NAME[-PRESET][-quick])")
    ap.add_argument("--until", type=float, default=None, help="simulated end time [s]")
    ap.add_argument("--output-every", type=float, default=None, help="snapshot interval [s]")
    ap.add_argument("--threads", type=int, default=None, help="OpenMP threads")
    cli.add_set_option(ap)
    ap.add_argument("--warm-start", nargs="?", const="library", default=None, metavar="FILE",
                    help="start from a developed state of the same particles instead of the lattice: the "
                         "packaged state of this case, dim and dx (`sphysics-rough warmstarts` lists them), or FILE "
                         "(flow.warm_start)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the outputs of an earlier run in the run folder (default: refuse)")
    ap.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                    help="continue the run in RUN_DIR from its last checkpoint (bitwise as if uninterrupted)")
    ap.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                    help="wall seconds between checkpoints (0: at every output; default time.checkpoint_every)")
    return ap


#: the console lines of this command (RUN/run.log, sphysics_rough.run_log) and its command line
_LOG: tuple[run_log.RunLog, str] | None = None


def _main(argv: list[str], ap: argparse.ArgumentParser) -> int:
    global _LOG
    args = ap.parse_args(argv)
    _check_flags(ap, args)
    if args.list:
        print(case_list())
        return 0
    with run_log.capture() as log:   # (written to RUN/run.log once the run folder is taken)
        _LOG = (log, f"{ap.prog} {shlex.join(argv)}")
        try:
            return _run_command(ap, args)
        finally:
            _LOG = None


def _open_log(run_dir: Path, resumed: bool) -> None:
    """RUN/run.log from here on (with the lines printed so far); a folder it cannot be written
    to is the run's own error to report, not the log's."""
    if _LOG is not None:
        try:
            _LOG[0].open(run_dir, resumed=resumed, command=_LOG[1])
        except OSError:
            pass


def _run_command(ap: argparse.ArgumentParser, args) -> int:
    if args.resume is not None:
        if _RANKS is not None and _RANKS.rank != 0:
            return _follow_resume(args)
        return _main_resume(ap, args)
    if not args.name:
        ap.error("a case name is required (or --list)")
    overrides = {}
    if args.checkpoint_every is not None:
        overrides["time.checkpoint_every"] = args.checkpoint_every
    try:
        overrides.update(cli.parse_overrides(args.set))
    except ValueError as exc:
        ap.error(str(exc))
    if args.warm_start is not None:
        overrides["flow.warm_start"] = args.warm_start
    try:
        cfg = load_case(args.name, quick=bool(args.quick), overrides=overrides, preset=args.preset, dim=args.dim)
        tag = "".join(f"-{t}" for t in (args.preset, f"{args.dim}d" if args.dim else None,
                                         "quick" if args.quick else None) if t)
        run_dir = args.out or Path("runs") / (cfg.name + tag)
        _check_run_dir(run_dir)
        est = resources.check_memory(cfg)
        print(f"{cfg.name}: about {est['particles']:,.0f} particles, {est['bytes'] / 2**20:,.0f} MiB "
              f"(estimated before allocating)")
        sim = Simulation(cfg, threads=args.threads)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if _RANKS is not None and _RANKS.rank != 0:
        return _follow_run(args, sim, run_dir)
    lock = _lock_or_none(run_dir)   # held from the first file removed to the last one written
    if lock is None:
        return 2
    with lock:
        return _start_run(args, cfg, sim, run_dir)


def _lock_or_none(run_dir: Path) -> contextlib.ExitStack | None:
    """The run folder's lock, held by the returned stack; None (the reason printed) when another
    run holds it."""
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(io.run_lock(run_dir))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    return stack


def _start_run(args, cfg: CaseConfig, sim: Simulation, run_dir: Path) -> int:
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
    _open_log(run_dir, resumed=False)
    print(f"{cfg.name}: {sim.n_particles} particles ({sim.initial.n_fluid} fluid), dim {cfg.dim}, "
          f"dx = {cfg.geometry.dx:g} m, h = {cfg.h:.4g} m, c0 = {cfg.c0:.3g} m/s -> {run_dir}")
    if cfg.flow.warm_start:
        print(warmstart.describe(cfg))
    print(expected_cost(cfg, sim.n_particles, args.until))
    if _RANKS is not None:
        _RANKS.go(True)
        if not _split(sim):
            return 2
    return _run_and_report(cfg, sim, run_dir, args, until=args.until, output_every=args.output_every,
                           resume_hint=f"--resume {run_dir}")


def _split(sim: Simulation) -> bool:
    """Splits the run over the ranks (every rank calls it); a refusal (a build without MPI, more
    ranks than the domain has cells for) is the same on every rank: said once, no rank left waiting."""
    try:
        info = sim.start_parallel(_RANKS.comm)
    except ValueError as exc:
        _ranks_finished()
        print(f"error: {exc}", file=sys.stderr)
        return False
    print(f"split over {info['ranks']} ranks ({info['ranks_x']} along x x {info['ranks_y']} along y), "
          f"{info['owned']} particles on rank 0")
    return True


def _ranks_finished() -> None:
    if _RANKS is not None:
        _RANKS.finished = True


def _follow_run(args, sim: Simulation, run_dir: Path) -> int:
    """A rank other than 0: waits for rank 0's checks, then runs its slab (rank 0 writes the files)."""
    if not _RANKS.go(False):
        return 2
    return _follow(sim, run_dir, args.until, args.output_every)


def _follow(sim: Simulation, run_dir: Path, until, output_every) -> int:
    """This rank's share of the run rank 0 leads (it writes the files)."""
    if not _split(sim):
        return 2
    try:
        sim.run(until=until, output_every=output_every, output_dir=run_dir, progress=False, handle_signals=True)
        _ranks_finished()
    except SimulationError:
        _ranks_finished()
        return 1
    except checkpoint.RunInterrupted as exc:
        _ranks_finished()
        return checkpoint.exit_code(exc.signum)
    # rank 0's figures read only files: nothing collective follows
    return 0


def _follow_resume(args) -> int:
    """A rank other than 0 of a resumed run: once rank 0 has checked and cleaned the folder, the
    same checkpoint restored here, then this rank's slab of the run."""
    if not _RANKS.go(False):
        return 2
    run_dir = args.resume
    ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(run_dir))
    sim = Simulation(checkpoint.config_of(ckpt), threads=args.threads)
    schedule = checkpoint.restore(sim, ckpt)
    if args.checkpoint_every is not None:
        sim.config = sim.config.with_overrides({"time.checkpoint_every": args.checkpoint_every})
    until = float(ckpt["attrs"]["until"]) if args.until is None else args.until
    output_every = schedule.output_every if args.output_every is None else args.output_every
    return _follow(sim, run_dir, until, output_every)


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
        # a finished run is reported before anything in its folder is touched
        ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(run_dir))
        if args.name:   # optional: the checkpoint knows its case; a name given must match it
            checkpoint.check_case_name(ckpt, load_case(args.name).name, run_dir)
        attrs = ckpt["attrs"]
        t_ckpt, until = float(attrs["time"]), float(attrs["until"]) if args.until is None else args.until
        if not math.isfinite(until):
            raise ValueError(f"--until {until!r} is out of range: must be a finite time > {t_ckpt:g} s")
        if until <= t_ckpt * (1 + 1e-12):
            print(f"{run_dir}: the run is complete at t = {t_ckpt:g} s (until = {until:g} s); "
                  f"give --until T with T > {t_ckpt:g} to extend it")
            return 0
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lock = _lock_or_none(run_dir)
    if lock is None:
        return 2
    with lock:
        try:
            # read again under the lock: a run that ended meanwhile may have left a newer checkpoint
            sim, schedule = resume(run_dir, threads=args.threads, overrides=overrides,
                                              expected_name=str(ckpt_name(ckpt)))
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return _continue_run(args, sim, schedule, run_dir, until)


def ckpt_name(ckpt: dict) -> str:
    """The case name stored in a checkpoint."""
    return checkpoint.config_of(ckpt).name


def _continue_run(args, sim: Simulation, schedule, run_dir: Path, until: float) -> int:
    cfg = sim.config
    output_every = schedule.output_every if args.output_every is None else args.output_every
    _open_log(run_dir, resumed=True)
    print(f"{cfg.name}: resuming {run_dir} at t = {sim.time:.6g} s, step {sim.step} "
          f"({sim.n_particles} particles) -> until t = {until:g} s")
    if _RANKS is not None:
        _RANKS.go(True)
        if not _split(sim):   # (it adopts the checkpoint's list as it stands: bitwise)
            return 2
    return _run_and_report(cfg, sim, run_dir, args, until=until, output_every=output_every,
                           resume_hint=f"--resume {run_dir}")


def _run_and_report(cfg: CaseConfig, sim: Simulation, run_dir: Path, args, *, until, output_every,
                    resume_hint: str) -> int:
    t0 = time.perf_counter()
    step0 = sim.step
    status = 0
    try:
        sim.run(until=until, output_every=output_every, output_dir=run_dir,
                progress=not args.no_progress, handle_signals=True)
        _ranks_finished()
    except SimulationError as exc:
        _ranks_finished()
        print(f"run stopped: {exc}\n(outputs written so far are in {run_dir})", file=sys.stderr)
        status = 1
    except checkpoint.RunInterrupted as exc:
        _ranks_finished()
        print(f"run interrupted: {exc}\nresume with: {cli.command_line('run', resume_hint)}", file=sys.stderr)
        return checkpoint.exit_code(exc.signum)
    except OSError as exc:   # disk full, a file-size or quota limit, the folder removed under the run
        ckpt = checkpoint.checkpoint_path(run_dir)
        print(f"run stopped: cannot write its outputs to {run_dir} ({exc.strerror or exc}); every file "
              f"already there is complete" + (f"; after freeing space, resume with: "
                                              f"{cli.command_line('run', resume_hint)}" if ckpt.is_file() else ""),
              file=sys.stderr)
        if probes._BROKEN_FILES:
            # HDF5 crashes the interpreter's clean-up when it closes a file whose writes failed;
            # every other file is closed and complete, so end the process here
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(1)
        return 1
    wall = time.perf_counter() - t0
    try:
        figures = make_figures(cfg, run_dir, sim)
    except OSError as exc:
        print(f"error: the run finished, but its figures and reports could not be written to {run_dir} "
              f"({exc.strerror or exc})", file=sys.stderr)
        return 1
    snaps = io.list_snapshots(run_dir)
    rate = sim.n_particles * (sim.step - step0) / wall if wall > 0 else 0.0
    print(f"done: t = {sim.time:.4f} s, {sim.step} steps, wall {wall:.1f} s, "
          f"{rate / 1e6:.2f} M particle-steps/s, {len(snaps)} snapshots")
    print("results: " + str(run_dir / "diagnostics.h5") + ", " + str(run_dir / "snapshots"))
    print("figures: " + ", ".join(str(p) for p in figures if p.suffix == ".png"))
    if len(snaps):
        try:
            print(f"ParaView/VisIt: {export.write_xdmf(run_dir)} (XDMF reader)")
        except OSError as exc:   # (its files are complete or absent: written atomically)
            print(f"run finished, but cannot write its outputs to {run_dir}: the ParaView export failed "
                  f"({exc.strerror or exc}); the run's other files are complete", file=sys.stderr)
            return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
