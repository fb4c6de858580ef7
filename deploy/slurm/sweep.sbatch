#!/usr/bin/env bash
# One shard of an oilfilm sweep per array task; every task writes its own parts of one
# results directory (on a file system all nodes share).
#
#   sbatch --array=0-7 deploy/slurm/sweep.sbatch STUDY.toml OUT_DIR
#   (or deploy/slurm/submit.sh 8 STUDY.toml OUT_DIR: the array plus the merge job)
#
# The shard comes from SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT (use a contiguous array,
# --array=0-<n-1>). --resume makes a requeued or re-submitted task continue where it
# stopped instead of starting over. OILFILM names the binary (default: oilfilm on PATH).
#SBATCH --job-name=oilfilm-sweep
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=oilfilm-sweep-%A_%a.out
#SBATCH --requeue
set -euo pipefail
study=${1:?usage: sbatch --array=0-<n-1> sweep.sbatch STUDY.toml OUT_DIR}
out=${2:?usage: sbatch --array=0-<n-1> sweep.sbatch STUDY.toml OUT_DIR}
# Cases run in parallel on the task's CPUs (results do not depend on the count).
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
exec "${OILFILM:-oilfilm}" run "$study" --out "$out" --resume
