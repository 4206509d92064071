#!/usr/bin/env bash
# Shared first steps of test.sh and run-demo.sh: install what is missing, then build.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
if ! command -v cargo >/dev/null 2>&1; then
  echo "gpu-style: cargo not found; install Rust 1.85 or newer (https://rustup.rs), then rerun" >&2
  exit 1
fi
cargo build --release --locked
