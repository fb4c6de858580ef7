#!/usr/bin/env bash
# Submits an oilfilm sweep as a Slurm job array of N shards and the merge job after it.
#
#   deploy/slurm/submit.sh N STUDY.toml OUT_DIR [extra sbatch options for the array...]
#
# Prints the two job ids ("<array id> <merge id>"). OUT_DIR must be on a file system that all
# nodes share. OILFILM (the binary) is passed through to the jobs.
set -euo pipefail
n=${1:?usage: submit.sh N STUDY.toml OUT_DIR [sbatch options]}
study=${2:?usage: submit.sh N STUDY.toml OUT_DIR [sbatch options]}
out=${3:?usage: submit.sh N STUDY.toml OUT_DIR [sbatch options]}
shift 3
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
array=$(sbatch --parsable --array="0-$((n - 1))" --chdir="$out" "$@" "$here/sweep.sbatch" "$(realpath "$study")" "$(realpath "$out")")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --chdir="$out" "$here/merge.sbatch" "$(realpath "$out")")
echo "$array ${merge%%;*}"
