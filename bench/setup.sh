#!/usr/bin/env bash
# Creates bench/.venv with PyTorch and safetensors for the side-by-side baseline.
#
# The CPU baseline needs only PyTorch's CPU build (about 200 MB installed). That build is not on
# PyPI: it comes from PyTorch's own wheel index, tried first. Where that index cannot be reached
# (a mirror of PyPI only, or no network), PyPI's torch is installed instead: the CUDA build, a
# 5.7 GB environment with its NVIDIA libraries, which runs the CPU baseline just the same and
# also gives `bench --paper-manifold STEPS --torch-device cuda` on a machine with an NVIDIA GPU.
# TORCH_INDEX_URL overrides the CPU index; TORCH_FROM_PYPI=1 skips it.
set -euo pipefail
cd "$(dirname "$0")"
[ -x .venv/bin/python ] || python3 -m venv .venv
pip=(.venv/bin/pip install -q --disable-pip-version-check)
cpu_index="${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}"
if .venv/bin/python -c 'import torch' 2>/dev/null; then
    echo "torch already in bench/.venv"
elif [ "${TORCH_FROM_PYPI:-0}" != 1 ] && timeout 600 "${pip[@]}" --index-url "$cpu_index" torch; then
    echo "installed PyTorch's CPU build from $cpu_index"
else
    echo "PyTorch's CPU wheel index ($cpu_index) could not be used: installing torch from PyPI," \
        "the CUDA build (about 5.7 GB)" >&2
    "${pip[@]}" torch
fi
"${pip[@]}" safetensors numpy
.venv/bin/python -c 'import torch, safetensors; print("torch", torch.__version__, "CUDA", torch.cuda.is_available())'
