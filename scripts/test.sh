#!/usr/bin/env bash
# The test command: installs what is missing (a Vulkan driver), builds, and runs every test on
# the GPU. GPU tests never skip: without a Vulkan adapter they fail with the install hint.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
echo "== Vulkan adapters"
./target/release/gpu-style devices
echo "== tests"
cargo test --release --locked "$@"
echo "== adapter that ran the GPU tests"
cargo test --release --locked -q --test kernels adapter_is_vulkan_and_printed -- --nocapture 2>&1 | grep -E 'adapter that ran|GPU tests run on'
