#!/usr/bin/env bash
# Creates bench/.venv with PyTorch (CPU is enough) and safetensors for the side-by-side baseline.
set -euo pipefail
cd "$(dirname "$0")"
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q --disable-pip-version-check torch safetensors numpy
.venv/bin/python -c 'import torch, safetensors; print("torch", torch.__version__)'
