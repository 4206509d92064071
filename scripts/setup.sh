#!/usr/bin/env bash
# Shared first steps of test.sh and run-demo.sh: install what is missing, then build.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
if ! command -v cargo >/dev/null 2>&1; then
  echo "gpu-style: cargo not found; install Rust 1.90 or newer (https://rustup.rs), then rerun" >&2
  exit 1
fi
# the locked dependencies need Rust 1.90 (Cargo.toml's rust-version): say so before a long build fails
rustc_minor=$(rustc --version 2>/dev/null | sed -nE 's/^rustc 1\.([0-9]+).*/\1/p')
if [ -n "$rustc_minor" ] && [ "$rustc_minor" -lt 90 ]; then
  echo "gpu-style: $(rustc --version) is too old: the locked dependencies need Rust 1.90 or newer (rustup update)" >&2
  exit 1
fi
cargo build --release --locked
