#!/usr/bin/env bash
# The main job on the embedded default: installs what is missing, builds, and runs style
# transfer on the shipped example clips with the shipped generator, then draws content, style
# and output side by side. Everything runs on the best Vulkan adapter, without downloaded data.
# Extra arguments go to `gpu-style transfer` (for instance --style-weight 0.5).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
mkdir -p target/demo
echo "== style transfer: the neutral example walk in the proud example's style"
./target/release/gpu-style transfer --content assets/clips/synth_neutral.bvh --style assets/clips/synth_proud.bvh -o target/demo/proud.bvh "$@"
echo "== the same walk with the limping example's contact timing, style unchanged"
./target/release/gpu-style transfer --content assets/clips/synth_neutral.bvh --style assets/clips/synth_neutral.bvh \
    --contact assets/clips/synth_limping.bvh -o target/demo/limp_timing.bvh
echo "== previews (content, style source, output)"
./target/release/gpu-style preview assets/clips/synth_neutral.bvh assets/clips/synth_proud.bvh target/demo/proud.bvh \
    --roles content,style,output -o target/demo/proud.gif
./target/release/gpu-style plot contacts assets/clips/synth_neutral.bvh assets/clips/synth_limping.bvh target/demo/limp_timing.bvh -o target/demo/limp_timing_contacts.png
./target/release/gpu-style view assets/clips/synth_neutral.bvh assets/clips/synth_proud.bvh target/demo/proud.bvh \
    --roles content,style,output -o target/demo/proud.html
outputs=(
    "target/demo/proud.bvh: the neutral example walk in the proud example's style"
    "target/demo/proud.gif: content, style source and output side by side"
    "target/demo/proud.html: the same three in a 3D player with contact timelines (open it in a browser)"
    "target/demo/limp_timing.bvh: the walk with the limping example's contact timing"
    "target/demo/limp_timing_contacts.png: contact timelines of content, contact clip and output"
)
# The real-data generator on real clips, where they are on this machine: the Bandai Namco clips
# (CC BY-NC 4.0, so they never ship) and the CMU clip of Debian's assimp-testmodels.
if data=$(./target/release/gpu-style shared-data 2>/dev/null); then
    echo "== the Bandai-trained generator: a held-out neutral walk in a held-out elderly walk's style"
    ./target/release/gpu-style transfer --model models/transfer_bandai.safetensors --content "$data/dataset-2_walk_normal_001.bvh" \
        --style "$data/dataset-2_walk_elderly_005.bvh" -o target/demo/bandai_elderly.bvh
    ./target/release/gpu-style view "$data/dataset-2_walk_normal_001.bvh" "$data/dataset-2_walk_elderly_005.bvh" target/demo/bandai_elderly.bvh \
        --roles content,style,output -o target/demo/bandai_elderly.html
    ./target/release/gpu-style preview "$data/dataset-2_walk_normal_001.bvh" "$data/dataset-2_walk_elderly_005.bvh" target/demo/bandai_elderly.bvh \
        --roles content,style,output -o target/demo/bandai_elderly.gif
    outputs+=("target/demo/bandai_elderly.{bvh,gif,html}: the Bandai generator on held-out Bandai clips")
    cmu=/usr/share/assimp/models/BVH/01_01.bvh
    if [[ -f $cmu ]]; then
        echo "== the same generator on a real CMU clip (31 joints, 120 fps), in the elderly style"
        ./target/release/gpu-style transfer --model models/transfer_bandai.safetensors --content "$cmu" \
            --style "$data/dataset-2_walk_elderly_005.bvh" -o target/demo/cmu_elderly.bvh
        ./target/release/gpu-style view "$cmu" target/demo/cmu_elderly.bvh --roles content,output -o target/demo/cmu_elderly.html
        outputs+=("target/demo/cmu_elderly.{bvh,html}: CMU 01_01 through the Bandai generator, on its own skeleton")
    fi
else
    echo "== (no shared Bandai data here: the real-data generator was not run; see the end)"
fi
echo
echo "outputs:"
for o in "${outputs[@]}"; do echo "  $o"; done
echo "The first part runs on our own synthetic example clips: the Bandai data's licence keeps its"
echo "clips out of the repository. With the Bandai archive in \$GPU_STYLE_SHARED_DIR/data (default"
echo "../shared/data), this script also runs the Bandai-trained generator on its held-out clips."
echo "On your own clips:"
echo "  ./target/release/gpu-style transfer --content WALK.bvh --style STYLE.bvh -o out.bvh"
echo "  ./target/release/gpu-style view WALK.bvh STYLE.bvh out.bvh --roles content,style,output -o out.html"
