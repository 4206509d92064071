#!/usr/bin/env bash
# Every network of the paper at the paper's sizes, on a real GPU, then the paper's tables:
# f_δ, the CVAE manifold (`paper` preset: 9 layers, d = 256, z = 8×256), the generator
# (`paper` preset: transformer d = 256, 3 layers), the style classifier behind FMD and SA, then
# `eval manifold` (Table 3) and `eval transfer` (Table 5). The shipped models are the `small`
# presets, trained on 2 CPU cores; this is the recipe for a machine that can do more.
#
#   scripts/train-paper.sh [DATA_DIR [OUT_DIR]]
#
# DATA_DIR: a folder of BVH clips (default: the Bandai Namco data, unpacked from
# ../shared/data when it is there). LAYOUT (default bandai) names how clips are labelled:
# bandai, style100, cmu or regex:… (see `gpu-style train manifold --help`). OUT_DIR defaults
# to target/paper. Each stage resumes from its checkpoint in OUT_DIR when the script is run
# again, so an interrupted run loses at most one save interval. Lengths, by environment:
# CONTACT_EPOCHS (30), MANIFOLD_EPOCHS (200), GENERATOR_STEPS (50000), CLASSIFIER_STEPS (2000);
# SMOKE=1 runs 3 steps of each, to check the chain end to end (a few minutes on lavapipe).
# The adapter is the best one found, or GPU_STYLE_DEVICE (an index or part of a name from
# `gpu-style devices`).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
GS=./target/release/gpu-style

DATA=${1:-}
if [ -z "$DATA" ]; then
  DATA=target/data/bandai-namco-2-locomotion/data
  if [ ! -d "$DATA" ]; then
    ARCHIVE=../shared/data/bandai-namco-2-locomotion.tar.xz
    if [ ! -f "$ARCHIVE" ]; then
      echo "train-paper: no DATA_DIR given and no $ARCHIVE to unpack; pass a folder of BVH clips" >&2
      exit 1
    fi
    mkdir -p target/data
    tar -xJf "$ARCHIVE" -C target/data
  fi
fi
[ -d "$DATA" ] || { echo "train-paper: $DATA is not a folder" >&2; exit 1; }
OUT=${2:-target/paper}
LAYOUT=${LAYOUT:-bandai}
mkdir -p "$OUT"

if [ "${SMOKE:-0}" = 1 ]; then
  CONTACT=(--max-steps 3); MANIFOLD=(--max-steps 3); GEN_STEPS=3; CLS_STEPS=3; PAIRS=(--pairs 3)
else
  CONTACT=(--epochs "${CONTACT_EPOCHS:-30}"); MANIFOLD=(--epochs "${MANIFOLD_EPOCHS:-200}")
  GEN_STEPS=${GENERATOR_STEPS:-50000}; CLS_STEPS=${CLASSIFIER_STEPS:-2000}; PAIRS=()
fi
# --resume FILE when FILE exists: each stage continues where a previous run of this script stopped
resume() { if [ -f "$1" ]; then echo --resume "$1"; fi; }
DATA_ARGS=(--data "$DATA" --layout "$LAYOUT")

echo "== f_δ (the paper's residual conv net; lr 1e-4, weight decay 1e-2)"
# the generator feeds f_δ the hip signal h on the device, so its f_δ reads h itself, in cm per
# frame (the paper's input); `gpu-style contacts` ships a travel-frame f_δ for use on its own
$GS train contact "${DATA_ARGS[@]}" "${CONTACT[@]}" --input hip --hip-units cm --out "$OUT/contact_net.safetensors" $(resume "$OUT/contact_net.safetensors")
echo "== the CVAE manifold, paper preset (lr 1e-4, weight decay 1e-2)"
$GS train manifold "${DATA_ARGS[@]}" --preset paper --frames 64 --batch 32 "${MANIFOLD[@]}" \
  --out "$OUT/manifold.safetensors" $(resume "$OUT/manifold.safetensors")
echo "== the generator, paper preset, through the frozen manifold and f_δ (lr 1e-4, weight decay 1e-4)"
$GS train transfer "${DATA_ARGS[@]}" --preset paper --manifold "$OUT/manifold.safetensors" \
  --contact-net "$OUT/contact_net.safetensors" --steps "$GEN_STEPS" --save-every 500 \
  --out "$OUT/transfer.safetensors" $(resume "$OUT/transfer.safetensors")
echo "== the style classifier behind FMD and SA"
$GS train classifier "${DATA_ARGS[@]}" --steps "$CLS_STEPS" --out "$OUT/classifier.safetensors"
echo "== Table 3: the manifold's reconstructions"
$GS eval manifold "${DATA_ARGS[@]}" --model "$OUT/manifold.safetensors" --json "$OUT/table3.json" | tee "$OUT/table3.md"
echo "== Table 5: style, contact and trajectory interpolation on the held-out split"
$GS eval transfer "${DATA_ARGS[@]}" --model "$OUT/transfer.safetensors" --classifier "$OUT/classifier.safetensors" \
  "${PAIRS[@]}" --json "$OUT/table5.json" | tee "$OUT/table5.md"
echo "models and tables in $OUT/"
