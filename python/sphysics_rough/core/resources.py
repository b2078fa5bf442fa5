"""Memory a case will need, estimated from its configuration before anything is allocated, and
the refusal when the machine cannot hold it (instead of a MemoryError traceback in numpy or an
abort in the Fortran allocator).

The estimate has three parts:
- the generator's lattice: geometry builds every lattice point of the box (walls included) and
  then keeps the fluid and boundary ones, so a large, mostly empty box costs its whole volume;
- the core's particle arrays (state, rates, start-of-step copies, SPS gradient and stress,
  shifting, scratch) and the neighbour list (48 slots per particle in 2D, 160 in 3D to start);
- the cell grid of the domain (cells of side 2h: head, count and start per cell).
"""
from __future__ import annotations

import math
import os

from ..model import core_manifest
from ..model.config import CaseConfig

NEIGHBOUR_SLOTS = {2: 48, 3: 160}
#: refuse above this share of the memory that is available now
USABLE_SHARE = 0.8


def particle_bytes(dim: int) -> int:
    """Bytes per particle in the core and its Python copies: the state's arrays (the core
    manifest's), the core's scratch and the neighbour list."""
    state = core_manifest.PARTICLE_ARRAYS
    doubles = (sum(a.width(dim) for a in state if a.type == "real")
               + max(dim * dim, 2 * dim + 1)   # rwork (permutation scratch)
               + 2 * dim + 9                   # the pair loop's neighbour record (pair_fields)
               + dim)                          # neighbour-list build positions
    ints = (sum(a.width(dim) for a in state if a.type == "integer")
            + 2                                # iwork, ghost
            + 2 + NEIGHBOUR_SLOTS[dim])        # neighbour counts; list slots
    python_copy = 8 * (2 * dim + 2) + 4   # the generated ParticleSet kept by the Simulation
    return 8 * doubles + 4 * ints + python_copy


def estimate(cfg: CaseConfig) -> dict:
    """particles, lattice_points, cells and bytes (the peak) of a case, before generation."""
    g, dim = cfg.geometry, cfg.dim
    walls = 2 * g.boundary_layers * g.dx
    if g.type in ("dambreak", "box_tank"):
        height = max(g.height, g.fill_depth)
    else:   # channels: the water, the bed below the datum, and room above the surface
        height = cfg.surface + 0.5 * g.fill_depth + g.headroom
    width = 0.5 * g.width if getattr(g, "symmetry_y", False) else g.width   # (half width at a symmetry plane)
    extents = [g.length + walls] + ([width + walls] if dim == 3 else []) + [height + walls]
    lattice = math.prod(max(e / g.dx, 1.0) for e in extents) * (2.0 if g.lattice == "bcc" else 1.0)
    interior = math.prod(max((e - walls) / g.dx, 0.0) for e in extents) * (2.0 if g.lattice == "bcc" else 1.0)
    depth = cfg.surface if g.type == "rough_channel" else g.fill_depth
    fluid = g.length * depth * (width if dim == 3 else 1.0) / g.dx ** dim
    particles = min(lattice, fluid + (lattice - interior))
    cells = math.prod(max(e / (2.0 * cfg.h), 1.0) for e in extents)
    lattice_bytes = lattice * (3 * 8 * dim + 4)          # the points, the kept copy, the masks
    core_bytes = particles * particle_bytes(dim) + cells * 12
    return {"particles": particles, "lattice_points": lattice, "cells": cells,
            "bytes": max(lattice_bytes + particles * 8 * (2 * dim + 2), core_bytes)}


def available_bytes() -> float | None:
    """Memory available now (MemAvailable of /proc/meminfo), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(cfg: CaseConfig) -> dict:
    """The estimate; a ValueError naming it and the machine's memory when it will not fit."""
    est = estimate(cfg)
    avail = available_bytes()
    if avail is not None and est["bytes"] > USABLE_SHARE * avail:
        raise ValueError(
            f"the case needs about {est['bytes'] / 2**30:.3g} GiB ({est['particles']:.3g} particles, a lattice of "
            f"{est['lattice_points']:.3g} points over the box, geometry.dx = {cfg.geometry.dx:g} m): this machine "
            f"has {avail / 2**30:.3g} GiB available; use a larger geometry.dx or a smaller box")
    return est


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, e.g. a batch job's share), else
    the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


#: thread counts above this multiple of the cores are refused (1000 threads on 2 cores ran 100x
#: slower); between the cores and it, a warning (a small CI runner may have fewer cores than a
#: test's 2 threads)
OVERSUBSCRIPTION_LIMIT = 4


def threads_rule(cores: int | None = None) -> str:
    """The allowed range of a thread count, in words, for the messages of every entry point."""
    cores = usable_cores() if cores is None else cores
    return (f"an integer in [1, {OVERSUBSCRIPTION_LIMIT * cores}] ({OVERSUBSCRIPTION_LIMIT} x the {cores} CPU cores "
            f"this process may use; above {cores} a warning: more threads than cores run slower)")


_WARNED: set = set()


def check_threads(threads, label: str = "threads = ") -> int:
    """A thread count checked against the cores (``label`` names the parameter: ``threads = `` in
    the API, ``--threads `` on a command line): a ValueError when it is not an integer >= 1 or above
    OVERSUBSCRIPTION_LIMIT x the cores; a RuntimeWarning (once per count) when above the cores."""
    import numbers
    import warnings
    cores = usable_cores()
    if (isinstance(threads, bool) or not isinstance(threads, numbers.Integral)
            or not 1 <= threads <= OVERSUBSCRIPTION_LIMIT * cores):
        raise ValueError(f"{label}{threads!r} is out of range: must be {threads_rule(cores)}")
    if threads > cores and int(threads) not in _WARNED:
        _WARNED.add(int(threads))
        warnings.warn(f"{label}{threads} is more than the {cores} CPU cores this process may use: the threads "
                      f"share them and the run is slower (a warning; above {OVERSUBSCRIPTION_LIMIT * cores} it is "
                      f"refused)", RuntimeWarning, stacklevel=3)
    return int(threads)
