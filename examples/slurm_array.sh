#!/bin/bash
# A sweep on a Slurm cluster as a job array, without Dask (docs/sweeps.md): each task runs one case by its
# index; the collecting job writes sweep.csv and the maps (it runs nothing if every case is done, and the
# missing or failed ones otherwise).
#
#   sbatch examples/slurm_array.sh                     # 18 tasks, one per case of examples/sweep_cor.toml
#   sbatch --dependency=afterany:<job id> --wrap "shoulder-drake sweep --config examples/sweep_cor.toml --out $SWEEP_DIR"
#
# SWEEP_DIR must be on a file system every node sees; the project installed in the venv below.
#SBATCH --job-name=shoulder-sweep
#SBATCH --array=1-18
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=01:00:00
set -euo pipefail
source "${VENV:-$HOME/shoulder-drake/.venv}/bin/activate"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
SWEEP_DIR="${SWEEP_DIR:-$HOME/sweeps/cor}"
shoulder-drake sweep --config "${CONFIG:-examples/sweep_cor.toml}" --out "$SWEEP_DIR" --case-index "$SLURM_ARRAY_TASK_ID"
