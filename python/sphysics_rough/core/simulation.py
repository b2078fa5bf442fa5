"""The run loop: a :class:`Simulation` builds the particles of a case, hands them to the
Fortran core and advances it, writing HDF5 snapshots and diagnostics as it goes."""
from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time as _time
from pathlib import Path

import numpy as np
import pandas as pd

from . import checkpoint, io, resources
from ..model import core_schema, geometry
from ._binding import CoreSolver, SimulationError, set_num_threads
from ..model.config import CaseConfig
from .probes import ProbeRecorder

__all__ = ["Simulation", "SimulationError", "resume"]


class Simulation:
    """One run of a case.

    >>> sim = Simulation(CaseConfig.from_toml("cases/dambreak.toml").quick_variant())
    >>> sim.run(until=0.2, output_every=0.05, output_dir="runs/dambreak")
    """

    def __init__(self, config: CaseConfig, *, threads: int | None = None,
                 particles: geometry.ParticleSet | None = None, core_options: dict | None = None) -> None:
        """``core_options``: core option values set last (after the profile), e.g. the exact
        h of an upstream case (sphysics_rough.legacy)."""
        # the arguments' types first: a wrong one would fail deep inside with a message naming nothing
        if not isinstance(config, CaseConfig):
            hint = (f" (a case by name: sphysics_rough.model.cases.load_case({str(config)!r}))"
                    if isinstance(config, (str, Path)) else "")
            raise TypeError(f"config = {config!r} must be a CaseConfig{hint}, got {type(config).__name__}")
        if particles is not None and not isinstance(particles, geometry.ParticleSet):
            raise TypeError(f"particles must be a sphysics_rough.model.geometry.ParticleSet (positions, velocities, "
                            f"density, mass, kind and the domain; or None: generated from the case), got "
                            f"{type(particles).__name__}")
        if core_options is not None and not isinstance(core_options, dict):
            raise TypeError(f"core_options = {core_options!r} must be a dict of core option values, got "
                            f"{type(core_options).__name__}")
        if core_options:   # kept in the configuration, so that the run's case.toml is the whole truth
            config = dataclasses.replace(config, core={**config.core, **core_options})
        config.validate()
        self.config = config
        if threads is not None:
            set_num_threads(threads)
        if particles is None:
            resources.check_memory(config)   # before the generator allocates the box's lattice
            try:
                particles = geometry.generate(config)
            except MemoryError:
                raise ValueError(f"not enough memory to generate the particles of case {config.name!r} "
                                 f"(about {resources.estimate(config)['particles']:.3g}; geometry.dx = "
                                 f"{config.geometry.dx:g} m): use a larger geometry.dx or a smaller box") from None
        self.initial = particles
        self._core = CoreSolver()
        self._load(self.initial)
        # virtual instruments, sampled by the core during advance (None: the case defines none)
        self.probes = ProbeRecorder.for_case(self._core, config)
        self._diag_rows: list[dict] = []
        self._rates_stale = False     # True after restoring a checkpoint without its last rates
        self.output_dir: Path | None = None
        self._resume_schedule = None   # set by checkpoint.restore: the run continues its outputs
        # a decomposed run (start_parallel): its communicator; rank 0 alone reads and writes files
        self._comm = None
        self._io_rank = True
        self._gathered_core = None

    # -- set-up -------------------------------------------------------------------------
    def _load(self, ps: geometry.ParticleSet) -> None:
        """The case's resolved core options (core_schema: from the case, its profile, its [core]
        table), the drag layer's frontal-area profile and the particles, then the core's set-up."""
        cfg, core = self.config, self._core
        core.resize(cfg.dim, ps.n)
        values = cfg.core_options(ps)
        core_schema.apply(core.options, values)
        if values["drag_cd"] > 0:
            from ..model.roughness import drag_profile
            bed = cfg.bed
            z, af = drag_profile(bed.sphere_diameter, bed.layers, scale=bed.drag_fraction)
            core.set_drag_profile(z, af)
        core.view("pos")[...] = ps.pos.T
        core.view("vel")[...] = ps.vel.T
        core.view("rho")[...] = ps.rho
        core.view("mass")[...] = ps.mass
        core.view("kind")[...] = ps.kind
        core.setup()

    # -- state --------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._core.time

    @property
    def step(self) -> int:
        return self._core.step

    @property
    def dt(self) -> float:
        return self._core.dt

    @property
    def n_particles(self) -> int:
        return self.initial.n

    def view(self, name: str) -> np.ndarray:
        """Zero-copy view of a core array, in the core's (cell-sorted) order."""
        return self._core.view(name)

    def advance(self, until: float = math.inf, max_steps: int = 2**31 - 1) -> int:
        """Steps the core to time ``until`` or for ``max_steps`` steps, whichever comes first,
        without outputs or diagnostics (run() is the loop with them); returns the steps taken."""
        step0 = self.step
        self._core.advance(float(until), int(max_steps))
        if self.step > step0:
            self._rates_stale = False
        return self.step - step0

    def record_diagnostics(self) -> dict:
        """Appends the diagnostics row of the current state (as run() does at each output)."""
        return self._record(0.0, 0.0)

    def sample_probes_now(self) -> None:
        """Takes one probe sample of the current state, outside the probe schedule."""
        self._core.probes_sample_now()

    def phase_seconds(self) -> dict[str, float]:
        """Wall seconds spent in each phase of the step loop since the last reset (sph_timers)."""
        return self._core.phase_seconds()

    def reset_phase_seconds(self) -> None:
        self._core.reset_phase_seconds()

    # -- the state a checkpoint carries ---------------------------------------------------
    def core_arrays(self, names) -> dict[str, np.ndarray]:
        """Views of the named per-particle core arrays, in the core's (cell-sorted) order."""
        return {name: self._reader.view(name) for name in names}

    def core_clock(self) -> dict:
        core = self._core
        return {"time": core.time, "step": core.step, "dt": core.dt, "dt_last": core.dt_last}

    def neighbour_reference(self) -> np.ndarray | None:
        """The positions of the last neighbour-list build (None before the first)."""
        return self._reader.neighbour_reference()

    def restore_core(self, arrays: dict, clock: dict, neighbour_reference=None) -> None:
        """Overwrites the core's arrays and clock (a checkpoint of the same case) and rebuilds its
        neighbour list from ``neighbour_reference`` exactly as it was."""
        core = self._core
        for name, data in arrays.items():
            view = core.view(name)
            if view.shape != data.shape:
                raise ValueError(f"checkpoint array {name!r} has shape {data.shape}, the core {view.shape}")
            view[...] = data
        core.set_clock(float(clock["time"]), float(clock["dt"]), float(clock["dt_last"]), int(clock["step"]))
        # an older checkpoint has no drag of its last evaluation: the budget waits for the next one
        self._rates_stale = "drag_acc" not in arrays
        if neighbour_reference is not None:
            core.restore_neighbour_list(neighbour_reference)

    def restore_run(self, diagnostics: pd.DataFrame, schedule) -> None:
        """The diagnostics so far and the output schedule of the run a checkpoint continues."""
        self._diag_rows = diagnostics.to_dict("records")
        self._resume_schedule = schedule

    def evaluate_rates(self) -> None:
        """One force evaluation of the current state without a step: acc, drho, xsph and the
        velocity gradient are refreshed in the core arrays (view them); the SPS stress and eddy
        viscosity computed from that gradient are used by the next evaluation."""
        self._core.evaluate_rates()
        self._rates_stale = False

    def state(self) -> dict[str, np.ndarray]:
        """A copy of the particle state in original particle order; vectors are (n, dim)."""
        core = self._reader
        order = np.argsort(core.view("id"), kind="stable")
        return {
            "pos": core.view("pos").T[order].copy(),
            "vel": core.view("vel").T[order].copy(),
            "rho": core.view("rho")[order].copy(),
            "press": core.view("press")[order].copy(),
            "mass": core.view("mass")[order].copy(),
            "kind": core.view("kind")[order].copy(),
        }

    # -- one run over several processes (docs/parallel.md) --------------------------------
    def start_parallel(self, comm, slabs_x: int = 0) -> dict[str, int]:
        """Splits this run over the ranks of the mpi4py communicator ``comm`` (every rank built the
        same case): from here each rank advances the particles of its block. ``slabs_x``: ranks
        along x (0: chosen, x first), the rest along y (3D). Returns parallel_info."""
        self._core.parallel_start(comm, slabs_x)
        self._comm = comm
        self._io_rank = comm.Get_rank() == 0
        if self.probes is not None and not self._io_rank:
            self.probes.discard = True   # every rank holds every sample (summed over ranks); rank 0 keeps them
        return self._core.parallel_info()

    @property
    def _reader(self):
        """Where outputs read the particle arrays: the core, or on rank 0 of a decomposed run
        during an output, the whole run gathered in the one-process order (_gathered)."""
        return self._gathered_core if self._gathered_core is not None else self._core

    @contextlib.contextmanager
    def _gathered(self):
        """Collective in a decomposed run: rank 0 reads the whole run (every rank's own particles
        merged by their cell at the last rebuild, which is the one-process order) while the block
        runs; yields whether this process is the one that reads and writes (always on one process)."""
        if self._comm is None:
            yield True
            return
        gathered = _GatheredCore.collect(self._core, self._comm)
        self._gathered_core = gathered
        try:
            yield gathered is not None
        finally:
            self._gathered_core = None

    def parallel_info(self) -> dict[str, int]:
        return self._core.parallel_info()

    def gather_state(self) -> dict[str, np.ndarray] | None:
        """state() of the whole run on rank 0 (None on the other ranks) of a decomposed run;
        state() on one process. Collective."""
        with self._gathered() as root:
            return self.state() if root else None

    def output_fields(self) -> dict[str, np.ndarray]:
        """Derived per-particle fields for the snapshots, in original particle order: the SPS
        eddy viscosity (runs with an SPS closure), div r and the free-surface flag (fluid with
        div r below probes.surface_threshold, as the wave probes use it)."""
        core = self._reader
        # div r first: its neighbour search may re-sort the particles by cell, and the order
        # must be that of the arrays after it (before 2026-12-22 a re-sort here scrambled div r
        # and the free-surface flag of that snapshot)
        div_r = core.free_surface_divergence()
        order = np.argsort(core.view("id"), kind="stable")
        div_r = div_r[order]
        out = {}
        if self.config.physics.viscosity in ("sps", "sps_modified"):
            out["nu_t"] = core.view("nu_t")[order].copy()
        fluid = core.view("kind")[order] == geometry.FLUID
        out["div_r"] = div_r
        out["free_surface"] = (fluid & (div_r < self.config.probes.surface_threshold)).astype(np.int8)
        return out

    def particles(self) -> pd.DataFrame:
        """The current particles as a DataFrame (index = particle id)."""
        df = io.state_to_frame(self.state())
        df.attrs["time"] = self.time
        df.attrs["step"] = self.step
        return df

    def diagnostics(self) -> pd.DataFrame:
        """Diagnostics recorded at each output so far."""
        return pd.DataFrame(self._diag_rows)

    def _record(self, wall: float, particle_steps_per_s: float) -> dict:
        d = self._core.diagnostics()   # (over all ranks in a decomposed run)
        with self._gathered() as root:
            row = self._record_row(d, wall, particle_steps_per_s) if root else None
        if self._comm is not None:
            row = self._comm.bcast(row, root=0)
        self._diag_rows.append(row)
        return row

    def _record_row(self, d: dict, wall: float, particle_steps_per_s: float) -> dict:
        row = {"time": self.time, "step": self.step, "dt": self._core.dt_last or self.dt}
        row.update(d)
        pos = self._reader.view("pos")
        fluid = self._reader.view("kind") == geometry.FLUID
        row["fluid_x_max"] = float(pos[0, fluid].max())
        row["fluid_z_max"] = float(pos[-1, fluid].max())
        # bulk velocity: mean streamwise velocity of the fluid above the datum (flow depth)
        above = fluid & (pos[-1] > self.config.datum)
        # exact sums (math.fsum): the same bits whatever the memory layout or the number of ranks
        row["bulk_u"] = math.fsum(self._reader.view("vel")[0, above]) / int(above.sum()) if above.any() else 0.0
        if self.config.geometry.type == "rough_channel":
            row.update(self._momentum_budget(fluid))
        row["wall_time"] = wall
        row["particle_steps_per_s"] = particle_steps_per_s
        return row

    def _momentum_budget(self, fluid) -> dict:
        """Streamwise forces on the fluid per unit bed area and density [m2/s2], from the rates
        of the last force evaluation: gravity, drag (bed and side walls, as the core applied it),
        and the rest, which (pair forces between fluid particles cancelling) is the force of the
        boundary particles."""
        cfg, core = self.config, self._reader
        m = core.view("mass")[fluid]
        gravity = math.fsum(m) * cfg.gravity_vector[0]
        total = math.fsum(m * core.view("acc")[0, fluid])
        drag = math.fsum(m * core.view("drag_acc")[fluid])
        area = cfg.geometry.length * (cfg.geometry.width * (0.5 if cfg.geometry.symmetry_y else 1.0)
                                      if cfg.dim == 3 else 1.0)
        scale = 1.0 / (area * cfg.physics.rho0)
        if self.step == 0 or self._rates_stale:   # no force evaluation of this state yet
            return {"force_gravity": gravity * scale, "force_drag": float("nan"), "force_boundary": float("nan")}
        return {"force_gravity": gravity * scale, "force_drag": drag * scale,
                "force_boundary": (total - gravity - drag) * scale}

    # -- running ------------------------------------------------------------------------
    def run(self, until: float | None = None, output_every: float | None = None,
            output_dir: str | Path | None = None, progress: bool = True,
            handle_signals: bool = False, overwrite: bool = False) -> pd.DataFrame:
        """Advances to time ``until`` (default: the case's end_time), recording diagnostics and,
        if ``output_dir`` is given, writing a snapshot every ``output_every`` seconds and a
        checkpoint every ``time.checkpoint_every`` seconds of wall time and at the end.
        Returns the diagnostics table. Raises SimulationError on blow-up, after writing
        the last good outputs and a snapshot of the failed state. With ``handle_signals``,
        SIGINT/SIGTERM write a checkpoint and raise checkpoint.RunInterrupted.
        After checkpoint.restore the run continues the interrupted run's output times.
        While it writes into ``output_dir`` the run holds its lock (io.run_lock): a second run into
        the same folder is refused.
        the same folder is refused. A folder holding an earlier run's snapshots is refused too (the
        two runs' files would mix beside one case.toml), unless ``overwrite`` (they are removed, as
        with --overwrite), this simulation wrote them, or it continues them (checkpoint.restore)."""
        until = _time_argument("until", until)
        output_every = _time_argument("output_every", output_every)
        if output_dir is None:
            return self._run(until, output_every, None, progress, handle_signals)
        if not self._io_rank:   # a decomposed run's other ranks: rank 0 holds the folder's lock
            return self._run(until, output_every, output_dir, False, handle_signals)
        if not isinstance(output_dir, (str, Path)):
            raise TypeError(f"output_dir = {output_dir!r} must be a folder path (str or pathlib.Path), got "
                            f"{type(output_dir).__name__}")
        with io.run_lock(output_dir):
            self._claim_output_dir(Path(output_dir), overwrite)
            return self._run(until, output_every, output_dir, progress, handle_signals)

    def _claim_output_dir(self, folder: Path, overwrite: bool) -> None:
        """Refuses (or with ``overwrite`` clears) another run's snapshots in ``folder`` (under its lock)."""
        ours = self._resume_schedule is not None or (
            self.output_dir is not None and self.output_dir.resolve() == folder.resolve())
        snaps = folder / "snapshots"
        old = sorted(snaps.glob("snap_*.h5")) if snaps.is_dir() else []
        if ours or not old:
            return
        if not overwrite:
            raise ValueError(f"output_dir {folder} already holds {len(old)} snapshots of an earlier run: choose "
                             f"another output_dir, or pass overwrite=True to replace them (or continue that run: "
                             f"sphysics_rough.core.simulation.resume({str(folder)!r}))")
        for p in old:
            p.unlink()
        checkpoint.checkpoint_path(folder).unlink(missing_ok=True)

    def _run(self, until, output_every, output_dir, progress: bool, handle_signals: bool) -> pd.DataFrame:
        until = self.config.time.end_time if until is None else until
        output_every = self.config.time.output_every if output_every is None else output_every
        if not (until >= self.time and math.isfinite(until)):
            raise ValueError(f"until = {until!r} is out of range: must be a finite time >= the current time "
                             f"{self.time:g} s")
        if not (output_every > 0 and math.isfinite(output_every)):
            raise ValueError(f"output_every = {output_every!r} is out of range: must be > 0")
        # SIGINT/SIGTERM are held from here on: one that arrives while the first files are written
        # stops the run at its first step boundary, with a checkpoint, as one during the run does
        stop = checkpoint.StopSignals(enabled=handle_signals and output_dir is not None)
        stop.__enter__()
        try:
            if output_dir is not None:
                self.output_dir = Path(output_dir)
                if self._io_rank:
                    self.output_dir.mkdir(parents=True, exist_ok=True)
                    io.atomic_text(self.output_dir / "case.toml", self.config.to_toml())
                if self.probes is not None and self._io_rank:
                    self.probes.open(self.output_dir / "probes.h5")
            t_start, wall_start, step_start = self.time, _time.perf_counter(), self.step
            if not self._diag_rows:
                self._record(0.0, 0.0)
                self._write_outputs()
            n = self.n_particles
            next_output = t_start + output_every
            resumed, self._resume_schedule = self._resume_schedule, None
            wall_offset = 0.0
            if resumed is not None:   # continue the checkpointed run's output times
                next_output, wall_offset = resumed.next_output, resumed.wall_time
            ckpt = None
            if self.output_dir is not None:
                ckpt = checkpoint.Checkpointer(self.output_dir, self.config.time.checkpoint_every)
                ckpt.last_wall = wall_offset
            bar = _progress_bar(until - t_start, enabled=progress, name=self.config.name)
        except BaseException:
            stop.__exit__(None, None, None)
            raise
        chunk = 10
        last_t = self.time
        try:
            while self.time < until - 1e-9 * max(self.dt, 1e-30):
                chunk, signum = self._agree(chunk, stop.signum)
                if ckpt is not None and signum is not None:   # (it came while outputs were written)
                    wall = _time.perf_counter() - wall_start
                    path = self._checkpoint(ckpt, checkpoint.Schedule(next_output, output_every, until,
                                                                      wall_offset + wall))
                    raise checkpoint.RunInterrupted(stop.signum, path, self.time, self.step)
                target = min(next_output, until)
                t0, s0 = _time.perf_counter(), self.step
                self._core.advance(target, chunk)
                self._rates_stale = False
                elapsed = _time.perf_counter() - t0
                if self.probes is not None:
                    self.probes.flush()   # samples reach probes.h5 as the run goes
                done = self.step - s0
                # aim at ~0.3 s of work per call so progress stays live
                if done > 0 and elapsed > 0:
                    chunk = int(min(max(1, done * 0.3 / elapsed), 100000))
                wall = _time.perf_counter() - wall_start
                rate = n * (self.step - step_start) / wall if wall > 0 else 0.0
                if bar is not None:
                    # the last step may end just past `until`: keep the bar within its total
                    bar.update(max(0.0, min(self.time, until) - last_t))
                    bar.set_postfix_str(f"step {self.step}, {rate / 1e6:.2f} M particle-steps/s", refresh=False)
                last_t = min(self.time, until)
                at_output = self.time >= target - 1e-9 * self.dt
                if at_output:
                    if target >= next_output - 1e-12:
                        # the next output time after the step just taken: a step longer than
                        # output_every skips the times it jumped over (no repeated rows, no
                        # zero-step loop when output_every << dt)
                        ahead = self.time + 1e-9 * self.dt - next_output   # (the tolerance of a reached target)
                        next_output += output_every * max(1, math.floor(ahead / output_every) + 1)
                    self._record(wall_offset + wall, rate)
                    self._write_outputs()
                due = ckpt is not None and ckpt.due(wall_offset + wall, at_output)
                due, signum = self._agree(due, stop.signum)
                if ckpt is not None and (signum is not None or due):
                    schedule = checkpoint.Schedule(next_output, output_every, until, wall_offset + wall)
                    path = self._checkpoint(ckpt, schedule)
                    if signum is not None:
                        raise checkpoint.RunInterrupted(signum, path, self.time, self.step)
            if ckpt is not None:   # the end state, so that a run can be extended with --resume
                wall = _time.perf_counter() - wall_start
                self._checkpoint(ckpt, checkpoint.Schedule(next_output, output_every, until, wall_offset + wall))
        except SimulationError:
            wall = wall_offset + _time.perf_counter() - wall_start
            self._record(wall, 0.0)
            self._write_outputs(failed=True)
            raise
        finally:
            stop.__exit__(None, None, None)
            if bar is not None:
                bar.close()
            if self.probes is not None:
                self.probes.release()   # the samples stored, probes.h5 alone in the folder
        return self.diagnostics()

    def _write_outputs(self, failed: bool = False) -> None:
        if self.output_dir is None:
            return
        with self._gathered() as root:
            if not root:
                return
            name = f"snap_{self.step:08d}{'_failed' if failed else ''}.h5"
            case_toml = self.config.to_toml()
            io.write_snapshot(self.output_dir / "snapshots" / name, {**self.state(), **self.output_fields()},
                              time=self.time, step=self.step, case=self.config.name, case_toml=case_toml)
            io.write_diagnostics(self.output_dir / "diagnostics.h5", self.diagnostics(), dim=self.config.dim,
                                 case_toml=case_toml)

    def _checkpoint(self, ckpt: "checkpoint.Checkpointer", schedule) -> Path:
        """ckpt.write; in a decomposed run rank 0 writes the whole run's checkpoint (the one-process
        file: it resumes on one process bitwise) while the others wait for it."""
        with self._gathered() as root:
            path = ckpt.write(self, schedule) if root else None
        if self._comm is not None:
            path = self._comm.bcast(path, root=0)
            ckpt.last_wall = schedule.wall_time
        return path

    def _agree(self, value, signum):
        """The run loop's decisions in a decomposed run, the same on every rank: rank 0's value
        (chunk length, checkpoint due) and a stop signal that reached any rank."""
        if self._comm is None:
            return value, signum
        value = self._comm.bcast(value, root=0)
        signums = self._comm.allgather(signum)
        return value, next((s for s in signums if s is not None), None)


class _GatheredCore:
    """The arrays of a decomposed run's particles on rank 0, in the one-process order: what the
    outputs, the diagnostics row and the checkpoint read there (the CoreSolver's view interface)."""

    NAMES = ("pos", "vel", "rho", "press", "mass", "kind", "id", "acc", "drag_acc", "nu_t") \
        + tuple(checkpoint.PARTICLE_ARRAYS) + tuple(checkpoint.OPTIONAL_ARRAYS)

    def __init__(self, arrays: dict, div_r: np.ndarray, reference, core) -> None:
        self._arrays, self._div_r, self._reference, self._core = arrays, div_r, reference, core

    @classmethod
    def collect(cls, core, comm) -> "_GatheredCore | None":
        """Collective: every rank sends its own particles with their cells; rank 0 merges them
        stably by cell (each cell is one rank's, in its order). None on the other ranks."""
        div_r = core.free_surface_divergence()   # first: it may rebuild the list (new arrays)
        own = core.view("ghost") == 0
        names = tuple(dict.fromkeys(cls.NAMES))
        mine = {name: np.ascontiguousarray(core.view(name)[..., own]) for name in names}
        mine["div_r"] = div_r[own]
        ref = core.neighbour_reference()
        mine["reference"] = None if ref is None else np.ascontiguousarray(ref[:, own])
        parts = comm.gather((core.parallel_cells()[own], mine), root=0)
        if comm.Get_rank() != 0:
            return None
        order = np.argsort(np.concatenate([p[0] for p in parts]), kind="stable")
        joined = {name: np.concatenate([p[1][name] for p in parts], axis=-1)[..., order] for name in names}
        div_r = np.concatenate([p[1]["div_r"] for p in parts])[order]
        refs = [p[1]["reference"] for p in parts]
        reference = None if any(r is None for r in refs) else np.concatenate(refs, axis=-1)[:, order]
        return cls(joined, div_r, reference, core)

    def view(self, name: str) -> np.ndarray:
        return self._arrays[name]

    def free_surface_divergence(self) -> np.ndarray:
        return self._div_r

    def neighbour_reference(self):
        return self._reference

    def __getattr__(self, name):   # the clock and the rest: the local core (the same on every rank)
        return getattr(self._core, name)


def _progress_bar(total: float, enabled: bool, name: str):
    if not enabled:
        return None
    from tqdm import tqdm

    # in a log file (not a terminal) print a line every 10 s instead of redrawing
    interactive = sys.stderr.isatty()
    return tqdm(total=total, unit="s(sim)", desc=name, file=sys.stderr,
                mininterval=0.5 if interactive else 10.0, ascii=not interactive,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.3f}/{total:.3f} s "
                           "[{elapsed}<{remaining}] {postfix}")


def _time_argument(name: str, value) -> float | None:
    """A time argument of run() as a float, or a TypeError naming it (a string or a bool is not a
    time: float('abc') would fail with a message that names no argument)."""
    import numbers
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} = {value!r} must be a number of seconds (int or float), got {type(value).__name__}")
    return float(value)


# -- continuing a run from its checkpoint (checkpoint.py reads and writes the files) -----------------
def resume(run_dir: str | Path, *, threads: int | None = None, overrides: dict | None = None,
           expected_name: str | None = None, ckpt: dict | None = None):
    """A Simulation continuing the run in ``run_dir`` from its checkpoint, with the folder
    cleaned of everything written after it. Returns (simulation, schedule).

    Everything is checked before anything in the folder is touched: the checkpoint must read, be
    of case ``expected_name`` (when given) and take the overrides, which may change only how the
    run is checkpointed (time.checkpoint_every). ``ckpt``: the checkpoint already read
    (checkpoint.read_checkpoint), so that a caller that looked at it first does not read it twice."""
    run_dir = Path(run_dir)
    if ckpt is None:
        ckpt = checkpoint.read_checkpoint(checkpoint.checkpoint_path(run_dir))
    cfg = checkpoint.config_of(ckpt)
    if expected_name is not None:
        checkpoint.check_case_name(ckpt, expected_name, run_dir)
    if overrides:
        allowed = {"time.checkpoint_every"}
        bad = sorted(set(overrides) - allowed)
        if bad:
            raise ValueError(f"cannot change {', '.join(bad)} when resuming: a resumed run continues the "
                             f"stored case (only {', '.join(sorted(allowed))} may change)")
    with io.run_lock(run_dir):   # the cleanup below must not remove a running run's files
        return _resume_locked(run_dir, cfg, ckpt, threads, overrides)


def _resume_locked(run_dir: Path, cfg: CaseConfig, ckpt: dict, threads, overrides):
    sim = Simulation(cfg, threads=threads)
    schedule = checkpoint.restore(sim, ckpt)
    if overrides:
        sim.config = cfg.with_overrides(overrides)
    checkpoint.clean_after(run_dir, int(ckpt["attrs"]["step"]))
    io.write_diagnostics(run_dir / "diagnostics.h5", sim.diagnostics(), dim=sim.config.dim,
                         case_toml=sim.config.to_toml())
    return sim, schedule
