#!/usr/bin/env bash
# The test command: installs what is missing (a Vulkan driver), builds, and runs every test on
# the GPU. GPU tests never skip: without a Vulkan adapter they fail with the install hint.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
echo "== Vulkan adapters"
./target/release/gpu-style devices
echo "== formatting and lints"
# rustfmt and clippy come with rustup's default profile; add them where they are missing
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    command -v rustup >/dev/null && rustup component add rustfmt clippy || true
fi
cargo fmt --check
cargo clippy --release --locked --all-targets -- -D warnings
echo "== tests"
cargo test --release --locked "$@"
echo "== kernel tests again with the shader compiler's bounds checks on"
# out-of-range reads and writes are clamped or dropped with checks on: a kernel whose result
# depends on one gives a different answer here than against the CPU reference
GPU_STYLE_BOUNDS_CHECKS=1 cargo test --release --locked -q --test ops
echo "== the prepared real-GPU check, at its CI size (scripts/gpu-check.sh --quick)"
OUT=target/gpu-check ./scripts/gpu-check.sh --quick --no-build --no-torch
echo "== adapter that ran the GPU tests"
cargo test --release --locked -q --test ops adapter_is_vulkan_and_printed -- --nocapture 2>&1 | grep -E 'adapter that ran|GPU tests run on'
