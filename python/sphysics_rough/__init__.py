"""sphysics_rough: weakly compressible SPH for turbulent open-channel flow over rough beds.

A modern-Fortran core (OpenMP) wrapped with f90wrap; this package writes cases, runs them
and reads the HDF5 results into pandas.
"""
from .core._binding import kernel_eval, max_threads, set_num_threads
from .model.config import CaseConfig
from .errors import (ConfigError, DensityOutOfWindow, NonFiniteState, ParticleLeftDomain, SimulationError,
                     TimeStepCollapse)
from .core.simulation import Simulation
from .version import __version__

__all__ = ["CaseConfig", "Simulation", "ConfigError", "SimulationError", "NonFiniteState", "DensityOutOfWindow",
           "ParticleLeftDomain", "TimeStepCollapse", "kernel_eval", "max_threads", "set_num_threads", "__version__"]
