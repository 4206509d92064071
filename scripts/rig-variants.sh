#!/usr/bin/env bash
# Builds the training folder of the shipped f_δ: the Bandai clips, plus each training-split clip
# retargeted onto the CMU skeleton of Debian's assimp-testmodels at 120 fps (named dataset-9_…,
# so the Bandai layout reads them). Test-split clips (FNV-1a of the file name % 10 == 0, the
# split every gpu-style model uses) get no variant, so their variants stay held out.
#   scripts/rig-variants.sh BANDAI_DATA_DIR OUT_DIR
set -euo pipefail
data=${1:?usage: rig-variants.sh BANDAI_DATA_DIR OUT_DIR}
out=${2:?usage: rig-variants.sh BANDAI_DATA_DIR OUT_DIR}
onto=/usr/share/assimp/models/BVH/01_01.bvh
bin=${GPU_STYLE:-./target/release/gpu-style}
[ -f "$onto" ] || { echo "rig-variants: $onto is missing (apt-get install assimp-testmodels)" >&2; exit 1; }
mkdir -p "$out"
ln -sf "$(cd "$data" && pwd)"/*.bvh "$out"/
python3 - "$data" <<'PY' | while read -r f; do
import os, sys
def fnv1a(b):
    h = 0xcbf29ce484222325
    for c in b:
        h = ((h ^ c) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h
d = sys.argv[1]
for name in sorted(os.listdir(d)):
    if name.endswith(".bvh") and fnv1a(name.encode()) % 10 != 0:
        print(os.path.join(d, name))
PY
  b=$(basename "$f")
  "$bin" retarget "$f" --onto "$onto" --fps 120 -o "$out/${b/dataset-2/dataset-9}" >/dev/null
done
echo "rig-variants: $(ls "$out" | wc -l) clips in $out"
