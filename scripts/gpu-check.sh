#!/usr/bin/env bash
# One prepared check for a machine with a real GPU and no network. Each stage has its own
# timeout, and everything it measures goes into $OUT (default target/gpu-check):
#
#   build          cargo build --release (skipped with --no-build or a brought --bin)
#   adapters       gpu-style devices
#   kernel tests   the op tests (tests/ops) on the adapter the backend picks (a discrete GPU
#                  before an integrated one before lavapipe), needing cargo
#   bench          gpu-style bench --json, PyTorch beside it when bench/.venv (or --torch-python)
#                  has torch
#   paper manifold gpu-style bench --paper-manifold STEPS --json: the paper preset's ms per step
#                  and peak device memory, PyTorch's on CUDA beside it when torch has CUDA
#
# Usage: scripts/gpu-check.sh [--quick] [--no-build] [--bin PATH] [--steps N]
#                             [--torch-python PATH | --no-torch] [--device NAME]
# --quick is the CI run on lavapipe: every stage, at small sizes, so the script cannot rot.
# The whole run stays under 8 minutes: the stage timeouts sum to 7.7 minutes at most (a brought
# build, --no-build or --bin, leaves the build's 3.5 minutes out).
# Exit status: 0 when every stage passed, 1 when any failed (each stage's log says which).
set -uo pipefail
cd "$(dirname "$0")/.."

quick=0 build=1 bin="" steps=20 torch_python="" device=""
while [ $# -gt 0 ]; do
    case "$1" in
        --quick) quick=1 ;;
        --no-build) build=0 ;;
        --bin) bin="$2"; build=0; shift ;;
        --steps) steps="$2"; shift ;;
        --torch-python) torch_python="$2"; shift ;;
        --no-torch) torch_python="none" ;;
        --device) device="$2"; shift ;;
        -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
        *) echo "gpu-check: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done
OUT="${OUT:-target/gpu-check}"
mkdir -p "$OUT"
bin="${bin:-target/release/gpu-style}"
if [ "$quick" = 1 ]; then
    steps=2
    t_build=300 t_tests=120 t_bench=120 t_paper=120
else
    t_build=210 t_tests=100 t_bench=80 t_paper=50
fi
common=()
[ -n "$device" ] && common+=(--device "$device")
torch=()
if [ "$torch_python" = none ]; then
    torch+=(--no-torch)
    torch_python=""
elif [ -n "$torch_python" ]; then
    torch+=(--torch-python "$torch_python")
elif [ ! -x bench/.venv/bin/python ]; then
    torch+=(--no-torch)
fi

failed=()
summary="$OUT/summary.txt"
: > "$summary"
# stage NAME SECONDS COMMAND...: runs it with its output in $OUT/NAME.log, records the result
stage() {
    local name="$1" limit="$2"
    shift 2
    local started=$SECONDS
    echo "== $name (at most ${limit} s)"
    timeout --kill-after=10 "$limit" "$@" > "$OUT/$name.log" 2>&1
    local rc=$?
    local took=$((SECONDS - started))
    local result="passed"
    if [ $rc = 124 ] || [ $rc = 137 ]; then
        result="timed out after ${limit} s"
    elif [ $rc != 0 ]; then
        result="failed (exit $rc)"
    fi
    [ "$result" = passed ] || failed+=("$name")
    printf '%-16s %-28s %4d s\n' "$name" "$result" "$took" | tee -a "$summary"
    [ "$result" = passed ] || tail -n 5 "$OUT/$name.log" | sed 's/^/    /'
    return 0
}

if [ "$build" = 1 ]; then
    stage build "$t_build" cargo build --release --locked
fi
if [ ! -x "$bin" ]; then
    echo "gpu-check: no gpu-style binary at $bin (build it, or give --bin PATH)" | tee -a "$summary"
    exit 1
fi
stage adapters 30 "$bin" devices
if command -v cargo >/dev/null 2>&1 && [ -f Cargo.toml ]; then
    if [ "$quick" = 1 ]; then
        # the CI run has just run every op test: one family keeps this stage's code path alive
        stage kernel-tests "$t_tests" env ${device:+GPU_STYLE_DEVICE="$device"} \
            cargo test --release --locked -q --test ops matmul
    else
        stage kernel-tests "$t_tests" env ${device:+GPU_STYLE_DEVICE="$device"} \
            cargo test --release --locked -q --test ops
    fi
else
    echo "kernel-tests    skipped: no cargo here (a brought build runs the other stages)" | tee -a "$summary"
fi
bench_args=(bench --json "${common[@]}" "${torch[@]}")
[ "$quick" = 1 ] && bench_args+=(--quick --models-only)
stage bench "$t_bench" sh -c '"$@" > "$0"' "$OUT/bench.json" "$bin" "${bench_args[@]}"
paper_args=(bench --json --paper-manifold "$steps" "${common[@]}" "${torch[@]}")
[ "$quick" = 1 ] && paper_args+=(--quick)
# PyTorch runs the paper manifold on CUDA where its torch has it
if [ "$quick" = 0 ]; then
    py="${torch_python:-bench/.venv/bin/python}"
    if [ -x "$py" ] && "$py" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
        paper_args+=(--torch-device cuda)
    fi
fi
stage paper-manifold "$t_paper" sh -c '"$@" > "$0"' "$OUT/paper_manifold.json" "$bin" "${paper_args[@]}"

if command -v python3 >/dev/null 2>&1 && [ -s "$OUT/paper_manifold.json" ]; then
    python3 - "$OUT/paper_manifold.json" <<'EOF' | tee -a "$summary"
import json, sys
j = json.load(open(sys.argv[1]))
m = j["paper_manifold"]
print(f"paper manifold on {j['adapter']}: {m['ms_per_step']:.1f} ms a step of {m['batch']} windows "
      f"({m['windows_per_s']:.1f} windows/s), peak device memory {m['peak_device_mib']:.1f} MiB")
t = j.get("pytorch")
if t:
    print(f"PyTorch on {t.get('device')}: {t['manifold_train_step_ms']:.1f} ms a step, "
          f"peak memory {t.get('manifold_peak_mib')} MiB; ours over PyTorch's time: {j['gpu_over_pytorch_time']:.2f}")
else:
    print(f"PyTorch: {j.get('pytorch_skipped')}")
EOF
fi
if [ ${#failed[@]} -gt 0 ]; then
    echo "gpu-check: failed: ${failed[*]} (logs in $OUT)" | tee -a "$summary"
    exit 1
fi
echo "gpu-check: every stage passed (results in $OUT)" | tee -a "$summary"
