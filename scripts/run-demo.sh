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
echo "outputs in target/demo/: proud.bvh and proud.gif (content, style, output side by side),"
echo "limp_timing.bvh and limp_timing_contacts.png (contact timelines: content, contact clip, output)"
echo "These run on our own synthetic example clips (the Bandai data's licence keeps its clips out of"
echo "the repository). On your own clips, or the Bandai data where you have it:"
echo "  ./target/release/gpu-style transfer --content WALK.bvh --style STYLE.bvh -o out.bvh"
echo "  ./target/release/gpu-style preview WALK.bvh STYLE.bvh out.bvh --roles content,style,output -o out.gif"
