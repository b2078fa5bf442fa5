#!/bin/bash
# The 3D flume (condition 8) split over ranks on a Slurm cluster (docs/parallel.md).
# One rank per socket with OpenMP threads inside is usually fastest; the answer is the same,
# bitwise, for any ranks x threads. Submit from the repository root: sbatch examples/slurm_condition8_3d.sh
#SBATCH --job-name=condition8-3d
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --signal=B:TERM@300        # SIGTERM 5 minutes before the limit: the run checkpoints and stops
set -euo pipefail
export OMP_NUM_THREADS=${SLURM_CPUS_PER_TASK}
export OMP_PLACES=cores OMP_PROC_BIND=close
RUN=runs/condition8-3d-${SLURM_JOB_ID}
# a finer 3D flume: --set geometry.dx=0.005 (about 0.26 M particles at full width: docs/parallel.md)
srun --cpu-bind=cores .venv/bin/python -m sphysics_rough.case condition8 --dim 3 --no-progress --out "$RUN" "$@"
# continue a stopped run with:  srun ... -m sphysics_rough.case --resume "$RUN"
