"""Whether this process is one of several that mpirun or srun started (docs/parallel.md)."""
from __future__ import annotations

import os

# the launchers' environment: OpenMPI, MPICH/Intel MPI (PMI), PMIx (Slurm's srun among others)
_SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def launched_ranks() -> int:
    """The number of processes mpirun or srun started for this command (1: not launched so)."""
    for key in _SIZE_VARIABLES:
        if os.environ.get(key, "").isdigit():
            return int(os.environ[key])
    return 1
