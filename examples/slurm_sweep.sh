#!/usr/bin/env bash
# A sweep as a Slurm job array: task K of N runs shard K/N of the sweep, and a
# last job, started when every shard has ended, merges them. The merged
# directory is byte for byte what the unsharded sweep writes.
#
#   sbatch --array=1-16 examples/slurm_sweep.sh          # the shards
#   sbatch --dependency=afterok:JOBID examples/slurm_sweep.sh merge
#
# Settings (environment): MS_BIN (the moment-servo binary), MS_OUT (the output
# root), MS_TARGET, MS_METHODS, MS_N, MS_SEED. The shard count is the array's
# size, so the merge job must be given the same MS_SHARDS as the array has tasks.
#SBATCH --job-name=moment-servo-sweep
#SBATCH --cpus-per-task=4
#SBATCH --time=01:00:00
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
bin=${MS_BIN:-moment-servo}
out=${MS_OUT:-out/sweep_${MS_TARGET:-star}}
args=(--target "${MS_TARGET:-star}" --methods "${MS_METHODS:-nn}" --n "${MS_N:-1000}" --seed "${MS_SEED:-1}" --renderer exact)

if [[ "${1:-}" == merge ]]; then
  shards=${MS_SHARDS:?set MS_SHARDS to the array size}
  dirs=()
  for k in $(seq 1 "$shards"); do dirs+=("$out/shard_$k"); done
  exec "$bin" merge "${dirs[@]}" --out "$out/merged"
fi

k=${SLURM_ARRAY_TASK_ID:?run as a job array: sbatch --array=1-N}
n=${SLURM_ARRAY_TASK_COUNT:?run as a job array}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
exec "$bin" sweep "${args[@]}" --shard "$k/$n" --out "$out/shard_$k"
