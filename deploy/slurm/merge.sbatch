#!/usr/bin/env bash
# Merges the parts of every shard into one ranked OUT_DIR/summary.parquet and
# timeseries.parquet. Submit with --dependency=afterok:<array job id> so it starts once every
# array task succeeded (submit.sh does); it fails, naming the missing candidates, when a
# shard's candidates are not all there.
#
#   sbatch --dependency=afterok:123 deploy/slurm/merge.sbatch OUT_DIR
#SBATCH --job-name=oilfilm-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=oilfilm-merge-%j.out
set -euo pipefail
out=${1:?usage: sbatch --dependency=afterok:<job> merge.sbatch OUT_DIR}
exec "${OILFILM:-oilfilm}" merge "$out"
