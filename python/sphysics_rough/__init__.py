"""sphysics_rough: weakly compressible SPH for turbulent open-channel flow over rough beds.

A modern-Fortran core (OpenMP) wrapped with f90wrap; this package writes cases, runs them
and reads the HDF5 results into pandas.

The public names below are imported on first use (PEP 562), as are the subpackages
(``sphysics_rough.core.io``): ``import sphysics_rough`` alone loads neither numpy, pandas, h5py nor
the Fortran core, so that ``sphysics-rough --version`` and ``--help`` answer at once.
"""
from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from .version import __version__

#: public name -> the module that defines it
_PUBLIC = {
    "kernel_eval": ".core._binding", "max_threads": ".core._binding", "set_num_threads": ".core._binding",
    "CaseConfig": ".model.config",
    "ConfigError": ".errors", "DensityOutOfWindow": ".errors", "NonFiniteState": ".errors",
    "ParticleLeftDomain": ".errors", "SimulationError": ".errors", "TimeStepCollapse": ".errors",
    "Simulation": ".core.simulation",
    "load_case": ".model.cases", "available_cases": ".model.cases",
    "Run": ".instruments.run_folder",
    "read_snapshot": ".core.io", "read_diagnostics": ".core.io", "list_snapshots": ".core.io",
    "read_probes": ".core.probes",
}

__all__ = ["load_case", "available_cases", "CaseConfig", "Simulation", "Run", "read_snapshot", "read_diagnostics",
           "list_snapshots", "read_probes", "ConfigError", "SimulationError", "NonFiniteState", "DensityOutOfWindow",
           "ParticleLeftDomain", "TimeStepCollapse", "kernel_eval", "max_threads", "set_num_threads", "__version__"]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name], __name__), name)
    elif not name.startswith("__") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f".{name}", __name__)   # a subpackage, as an eager import gave it
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


if TYPE_CHECKING:   # the same names, for type checkers and editors
    from .core._binding import kernel_eval, max_threads, set_num_threads  # noqa: F401
    from .model.config import CaseConfig  # noqa: F401
    from .errors import (ConfigError, DensityOutOfWindow, NonFiniteState, ParticleLeftDomain,  # noqa: F401
                         SimulationError, TimeStepCollapse)
    from .core.simulation import Simulation  # noqa: F401
    from .model.cases import available_cases, load_case  # noqa: F401
    from .instruments.run_folder import Run  # noqa: F401
    from .core.io import list_snapshots, read_diagnostics, read_snapshot  # noqa: F401
    from .core.probes import read_probes  # noqa: F401
