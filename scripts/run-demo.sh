#!/usr/bin/env bash
# The main job on the embedded default: installs what is missing, builds, runs the shipped
# contact net on the shipped example clips, then trains and evaluates the contact net on the
# built-in synthetic gait set, on the best Vulkan adapter.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
echo "== the shipped contact net f_δ on the shipped example clips (contact precision-recall)"
./target/release/gpu-style eval contact --model models/contact_net_bandai.safetensors --data assets/clips --layout cmu --all
echo "== training f_δ on the built-in synthetic gait set"
exec ./target/release/gpu-style demo "$@"
