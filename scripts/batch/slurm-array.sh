#!/usr/bin/env bash
# A Slurm array job that stylises a motion library: task i of N runs shard i/N.
#   sbatch --array=0-15 scripts/batch/slurm-array.sh takes/ styles/ out/
# N is the array's size (SLURM_ARRAY_TASK_COUNT). Resubmit the same line to finish what failed
# or was killed: finished pairs are skipped. Then join the manifests:
#   gpu-style manifest merge out/manifest.shard-*-of-16.jsonl -o out/manifest.jsonl
#SBATCH --job-name=gpu-style-transfer
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=gpu-style-%A_%a.log
set -euo pipefail
content=${1:?content clip, folder, glob or @list}
style=${2:?style clip, folder, glob or @list}
out=${3:?output folder}
shift 3
exe=${GPU_STYLE:-$(dirname "$0")/../../target/release/gpu-style}
: "${SLURM_ARRAY_TASK_ID:?run this under sbatch --array}"
count=${SLURM_ARRAY_TASK_COUNT:-$(( ${SLURM_ARRAY_TASK_MAX:?} - ${SLURM_ARRAY_TASK_MIN:-0} + 1 ))}
exec "$exe" transfer --content "$content" --recursive --style "$style" -o "$out" --shard "$SLURM_ARRAY_TASK_ID/$count" "$@"
