"""The one place that touches the f90wrap-generated module.

Names of options map to the Fortran enumerations here; everything else in the package
talks to the core through :class:`CoreSolver`. Views returned by :meth:`CoreSolver.view`
are zero-copy (float64, Fortran order) and stay valid while the solver lives and no
resize happens; copy them to keep data.
"""
from __future__ import annotations

import numpy as np

from .. import _fortran as _core
from ..model import core_manifest, core_schema
from .. import errors
from ..errors import ConfigError, SimulationError  # noqa: F401  (re-exported)

# the codes of the core's choices, from the option table that generates sph_options
KERNEL_CODES = core_schema.codes("kernel")
VISCOSITY_CODES = core_schema.codes("viscosity")
INTEGRATOR_CODES = core_schema.codes("integrator")
# the core's diagnostics row, from the core manifest (which generates the Fortran side)
DIAGNOSTIC_NAMES = core_manifest.DIAGNOSTIC_NAMES
N_DIAGNOSTICS = len(DIAGNOSTIC_NAMES)


def _api():
    return _core.sph_api


def _call(name: str, *args, error: type = ConfigError, solver=None):
    """Calls the core routine ``name``: the one place where a core failure (RuntimeError from
    the f90wrap wrapper, with the routine's errmsg) becomes a package exception. ``error`` is
    the class for routines that fail one way; advance reads the solver's error code instead."""
    try:
        return getattr(_api(), name)(*args)
    except RuntimeError as exc:
        message = str(exc).strip()
        if solver is None:
            raise error(message) from None
        raise errors.from_core(int(solver.error_code), message, default=error, step=int(solver.step),
                               time=float(solver.time), particle=int(solver.error_particle)) from None


class _OwnedArray:
    """Exposes a Fortran array through the array interface while holding its solver: a numpy
    view made from it has this object as its base, so the solver outlives every view."""

    __slots__ = ("__array_interface__", "_array", "_owner")

    def __init__(self, array: np.ndarray, owner: "CoreSolver") -> None:
        self.__array_interface__ = array.__array_interface__
        self._array, self._owner = array, owner


class CoreSolver:
    """Owns one Fortran solver_t; the Python object keeps it (and its views) alive."""

    def __init__(self) -> None:
        self._s = _core.Sph_Solver.solver_t()

    # -- storage ------------------------------------------------------------------------
    def resize(self, dim: int, n: int) -> None:
        _call("api_resize", self._s, int(dim), int(n), error=ConfigError)

    def view(self, name: str) -> np.ndarray:
        """Zero-copy numpy view of a particle array (vectors are (dim, n)). The view keeps this
        solver alive: memory it points to is never freed (or reused by another solver) under it."""
        return np.asarray(_OwnedArray(getattr(self._s.particles, name), self))

    @property
    def options(self):
        return self._s.opt

    # -- running ------------------------------------------------------------------------
    def setup(self) -> None:
        _call("api_setup", self._s, error=ConfigError)

    def advance(self, t_end: float, max_steps: int) -> None:
        _call("api_advance", self._s, float(t_end), int(max_steps), error=SimulationError, solver=self._s)

    def evaluate_rates(self) -> None:
        """One force evaluation on the current state, no step (rates in acc, drho, xsph)."""
        _call("api_evaluate_rates", self._s, error=SimulationError)

    def set_drag_profile(self, z, af) -> None:
        """The bed frontal-area profile a_f(z) of the drag term (uniformly spaced z)."""
        z = np.ascontiguousarray(z, dtype=np.float64)
        af = np.ascontiguousarray(af, dtype=np.float64)
        _call("api_set_drag_profile", self._s, z, af, error=ConfigError)

    # -- several processes (sph_parallel) -------------------------------------------------
    def parallel_start(self, comm, slabs_x: int = 0) -> None:
        """Splits the run over the ranks of ``comm`` (an mpi4py communicator), after setup, every
        rank holding the same particles; ``slabs_x`` ranks along x (0: chosen), the rest along y
        (3D). Particle views are stale after every advance then."""
        _call("api_parallel_start", self._s, int(comm.py2f()), int(slabs_x), error=ConfigError)

    def parallel_info(self) -> dict[str, int]:
        """built_with_mpi, decomposed, rank, ranks, owned (particles advanced here), halo
        (copies of other ranks' particles here), rebuilds, rebalances (slab boundaries moved)."""
        info = np.zeros(10, dtype=np.int32)
        _api().api_parallel_info(self._s, info)
        keys = ("built_with_mpi", "decomposed", "rank", "ranks", "owned", "halo", "rebuilds", "rebalances",
                "ranks_x", "ranks_y")
        return dict(zip(keys, (int(v) for v in info)))

    def parallel_seconds(self) -> dict[str, float]:
        """This rank's wall seconds in reductions, particle messages (halo, migration) and the
        rebuilds' packing and sorting, since the start (a decomposed run; zero otherwise)."""
        out = np.zeros(3, dtype=np.float64)
        _api().api_parallel_seconds(self._s, out)
        return dict(zip(("reductions", "particle_messages", "rebuild_packing"), out.tolist()))

    def parallel_cells(self) -> np.ndarray:
        """The neighbour cell of each local particle at the last rebuild (a decomposed run)."""
        cells = np.zeros(int(self._s.particles.n), dtype=np.int32)
        _call("api_parallel_cells", self._s, cells, error=ConfigError)
        return cells

    def diagnostics(self) -> dict[str, float]:
        out = np.zeros(N_DIAGNOSTICS, dtype=np.float64, order="F")
        _call("api_diagnostics", self._s, out, error=ConfigError)
        return dict(zip(DIAGNOSTIC_NAMES, out.tolist()))

    def phase_seconds(self) -> dict[str, float]:
        """Wall time per phase of the time step summed since set-up (sph_timers), in seconds."""
        names = _api().api_phase_names()
        if isinstance(names, bytes):
            names = names.decode()
        return dict(zip(names.strip().split(","), np.asarray(self._s.phase_seconds).tolist()))

    def reset_phase_seconds(self) -> None:
        self._s.phase_seconds[...] = 0.0

    # -- virtual instruments (sphysics_rough.core.probes) ---------------------------------------
    def probes_setup(self, kinds, positions, *, interval: float, start: float, diameter: float, height: float,
                     lowpass_hz: float, surface_threshold: float) -> int:
        """Defines the probes: one kind code (sph_probes) and one position (up to 3 coordinates,
        the kind's own first) per probe; returns the number of values per sample row."""
        n = len(kinds)
        xyz = np.zeros((max(1, n), core_schema.MAX_DIM))
        for k, pos in enumerate(positions):
            xyz[k, :len(pos)] = pos
        codes = np.asarray(list(kinds) or [0], dtype=np.int32)
        n_cols = _call("api_probes_setup", self._s, n, codes, np.ascontiguousarray(xyz.ravel()), float(interval),
                       float(start), float(diameter), float(height), float(lowpass_hz), float(surface_threshold),
                       error=ConfigError)
        return int(n_cols)

    def probes_take(self, n_cols: int) -> dict[str, np.ndarray]:
        """The samples taken since the last call: time, step (m,) and values (m, n_cols), each
        row the probes' values probe after probe."""
        m = int(_api().api_probes_pending(self._s))
        bufs = [np.zeros(max(1, k), dtype=np.float64) for k in (m, m, m * n_cols)]
        _call("api_probes_take", self._s, *bufs, error=ConfigError)
        t, step, values = bufs
        return {"time": t[:m], "step": step[:m].astype(np.int64), "values": values[:m * n_cols].reshape(m, n_cols)}

    def probes_sample_now(self) -> None:
        _call("api_probes_sample_now", self._s, error=ConfigError)

    def probes_state(self, n: int) -> dict:
        """The probes' carried-over state for a checkpoint: next_k (index of the next scheduled
        sample), next_time, and per probe the low-pass memory fstate (n, 4) and fstarted (n,)
        (used by the kinds that filter). Pending samples must have been taken (probes_take) first."""
        k = max(1, int(n))
        fstate = np.zeros(4 * k, dtype=np.float64)
        fstarted = np.zeros(k, dtype=np.int32)
        next_k, next_time = _call("api_probes_get_state", self._s, fstate, fstarted, error=ConfigError)
        return {"next_k": int(next_k), "next_time": float(next_time),
                "fstate": fstate.reshape(k, 4)[:n].copy(), "fstarted": fstarted[:n].copy()}

    def set_probes_state(self, next_k: int, fstate, fstarted) -> None:
        """Restores :meth:`probes_state` (same probes); empties the pending-sample buffer."""
        fstate = np.asarray(fstate, dtype=np.float64).reshape(-1, 4)
        fstarted = np.asarray(fstarted, dtype=np.int32).ravel()
        if len(fstate) == 0:   # no probes: the core keeps one unused slot
            fstate, fstarted = np.zeros((1, 4)), np.zeros(1, dtype=np.int32)
        _call("api_probes_set_state", self._s, int(next_k), np.ascontiguousarray(fstate.ravel()),
                                        np.ascontiguousarray(fstarted), error=ConfigError)

    def free_surface_divergence(self) -> np.ndarray:
        """div r of every particle, in the core's order (see view("id"))."""
        _call("api_update_grid", self._s, error=ConfigError)   # (it may change a rank's count)
        out = np.zeros(int(self._s.particles.n), dtype=np.float64)
        _call("api_free_surface_divergence", self._s, out, error=ConfigError)
        return out

    @property
    def time(self) -> float:
        return float(self._s.time)

    @property
    def step(self) -> int:
        return int(self._s.step)

    @property
    def dt(self) -> float:
        return float(self._s.dt)

    @property
    def dt_last(self) -> float:
        return float(self._s.dt_last)

    # -- checkpoints --------------------------------------------------------------------
    def neighbour_reference(self) -> np.ndarray | None:
        """Positions (dim, n) at the last neighbour-list build, in the core's order; None
        before the first build."""
        p = self._s.particles
        ref = np.zeros((int(p.dim), int(p.n)), dtype=np.float64, order="F")
        valid = _api().api_get_neighbour_reference(self._s, ref)
        return ref if int(valid) == 1 else None

    def restore_neighbour_list(self, pos_ref) -> None:
        """Rebuilds the neighbour list of a checkpoint (particle arrays already restored)."""
        ref = np.asfortranarray(pos_ref, dtype=np.float64)
        _call("api_restore_neighbour_list", self._s, ref, error=ConfigError)

    def set_clock(self, time: float, dt: float, dt_last: float, step: int) -> None:
        _call("api_set_clock", self._s, float(time), float(dt), float(dt_last), int(step), error=ConfigError)


def kernel_eval(kernel: str, dim: int, h: float, r) -> tuple[np.ndarray, np.ndarray]:
    """W(r) and F(r) = (1/r) dW/dr of a kernel, evaluated by the Fortran core."""
    if kernel not in KERNEL_CODES:
        raise ValueError(f"kernel = {kernel!r} is not allowed: must be one of {', '.join(KERNEL_CODES)}")
    r = np.ascontiguousarray(r, dtype=np.float64)
    w = np.zeros_like(r)
    f = np.zeros_like(r)
    _call("api_kernel_eval", KERNEL_CODES[kernel], int(dim), float(h), r, w, f, error=ConfigError)
    return w, f


def set_num_threads(n: int) -> None:
    """OpenMP threads for the following calls (results do not depend on it): an integer from 1 to
    the cores this process may use (resources.check_threads), checked where the run executes."""
    from .resources import check_threads
    _call("api_set_num_threads", check_threads(n), error=ConfigError)


def max_threads() -> int:
    return int(_api().api_max_threads())
