#!/usr/bin/env bash
# The README's transfer figures: held-out Bandai test walks as content, on the Bandai rig and
# retargeted onto the CMU skeleton of Debian's assimp-testmodels at 120 fps, each with three
# held-out style clips of other styles; every output raw (--no-foot-lock) and as shipped (the
# default lock), measured by `gpu-style analyze output` from the BVH files alone, with Fv split
# into its parts while planted and in the air (a foot that skims the floor in its swing).
#   scripts/transfer-report.sh BANDAI_DATA_DIR OUT_DIR [extra transfer options...]
# Then contact control: each content as its own style, with each style clip as --contact.
# Prints the tables (medians and worst values per rig) and writes OUT_DIR/report.json; what
# transfer says on stderr goes to OUT_DIR/log.txt.
set -euo pipefail
data=${1:?usage: transfer-report.sh BANDAI_DATA_DIR OUT_DIR [transfer options]}
out=${2:?usage: transfer-report.sh BANDAI_DATA_DIR OUT_DIR [transfer options]}
shift 2
bin=${GPU_STYLE:-./target/release/gpu-style}
onto=/usr/share/assimp/models/BVH/01_01.bvh
[ -f "$onto" ] || { echo "transfer-report: $onto is missing (apt-get install assimp-testmodels)" >&2; exit 1; }
mkdir -p "$out"
trap 'echo "transfer-report: a step failed; what transfer said is in $out/log.txt" >&2' ERR
# every clip here is in the test split (FNV-1a of the file name % 10 == 0): no model saw it
bandai_content="walk_normal_003 walk_feminine_009 walk_youthful_011"
cmu_content="walk_feminine_003 walk_masculine_025"
styles="walk_elderly_005 walk_exhausted_010 walk_active_020"
pairs=()
for c in $bandai_content; do pairs+=("bandai $data/dataset-2_$c.bvh $c"); done
for c in $cmu_content; do
  "$bin" retarget "$data/dataset-2_$c.bvh" --onto "$onto" --fps 120 -o "$out/cmu_$c.bvh" >/dev/null
  pairs+=("cmu $out/cmu_$c.bvh $c")
done
for p in "${pairs[@]}"; do
  read -r rig content name <<<"$p"
  for s in $styles; do
    style="$data/dataset-2_$s.bvh"
    for mode in raw locked; do
      o="$out/${rig}_${name}__${s}_$mode.bvh"
      flag=(); [ "$mode" = raw ] && flag=(--no-foot-lock)
      "$bin" transfer --content "$content" --style "$style" "${flag[@]}" "$@" -o "$o" >/dev/null 2>>"$out/log.txt"
      "$bin" analyze output "$o" --content "$content" --style "$style" --json >"${o%.bvh}.json"
    done
  done
done
# contact control: content and style from one clip, the contact timing from a walk of
# another style (time-warped to the content's length)
for p in "${pairs[@]}"; do
  read -r rig content name <<<"$p"
  for s in $styles; do
    contact="$data/dataset-2_$s.bvh"
    o="$out/contact_${rig}_${name}__$s.bvh"
    "$bin" transfer --content "$content" --style "$content" --contact "$contact" "$@" -o "$o" >/dev/null 2>>"$out/log.txt"
    "$bin" analyze output "$o" --content "$content" --contact "$contact" --json >"${o%.bvh}.json"
  done
done
python3 - "$out" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
rows = {}
for f in sorted(glob.glob(os.path.join(out, "[bc][am]*_raw.json")) + glob.glob(os.path.join(out, "[bc][am]*_locked.json"))):
    base = os.path.basename(f)[:-5]
    rig, mode = base.split("_")[0], base.rsplit("_", 1)[1]
    d = json.load(open(f))
    o, c, a = d["clips"]["output"], d["clips"]["content"], d["output_against"]["trajectory"]
    rows.setdefault((rig, mode), []).append({
        "fv_ratio": o["fv"] / max(c["fv"], 1e-9),
        "fv_planted": o["fv_planted"],
        "fv_in_air": o["fv_in_air"],
        "content_fv_planted": c["fv_planted"],
        "content_fv_in_air": c["fv_in_air"],
        "xz_cm": a["hips_xz_error_cm"],
        "facing_deg": a["facing_error_deg"],
        "hips_height_cm": a["hips_height_difference_cm"],
        "pitch_deg": statistics.mean(o["planted_foot_pitch_deg"]) - statistics.mean(c["planted_foot_pitch_deg"]),
        "toe_height_cm": statistics.mean(o["planted_toe_height_cm"]) - statistics.mean(c["planted_toe_height_cm"]),
        "stance": statistics.mean(o["stance"]),
        "content_stance": statistics.mean(c["stance"]),
        "steps_per_s": o["steps_per_s"],
        "content_steps_per_s": c["steps_per_s"],
        "style_steps_per_s": d["clips"]["style"]["steps_per_s"],
    })
report = {}
for (rig, mode), rs in sorted(rows.items()):
    keys = rs[0].keys()
    report[f"{rig} {mode}"] = {
        k: {"median": statistics.median(r[k] for r in rs),
            "mean": statistics.mean(r[k] for r in rs),
            "worst": max((r[k] for r in rs), key=abs)} for k in keys} | {"pairs": len(rs)}
json.dump(report, open(os.path.join(out, "report.json"), "w"), indent=1)
print("| rig, output | pairs | Fv / content: median (worst) | Fv planted + in the air, cm/frame: output (content) | hips XZ cm | facing ° | hips height cm | foot pitch ° | toe height cm | stance (content) | steps/s: output / content / style |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for name, r in report.items():
    m = lambda k: r[k]["mean"]
    print(f"| {name} | {r['pairs']} | {r['fv_ratio']['median']:.2f}× ({r['fv_ratio']['worst']:.2f}) | "
          f"{m('fv_planted'):.2f} + {m('fv_in_air'):.2f} ({m('content_fv_planted'):.2f} + {m('content_fv_in_air'):.2f}) | "
          f"{m('xz_cm'):.2f} ({r['xz_cm']['worst']:.2f}) | {m('facing_deg'):.2f} | {m('hips_height_cm'):+.2f} | "
          f"{m('pitch_deg'):+.1f} | {m('toe_height_cm'):+.2f} | {m('stance'):.2f} ({m('content_stance'):.2f}) | "
          f"{m('steps_per_s'):.2f} / {m('content_steps_per_s'):.2f} / {m('style_steps_per_s'):.2f} |")
contact = {}
for f in sorted(glob.glob(os.path.join(out, "contact_*.json"))):
    rig = os.path.basename(f).split("_")[1]
    d = json.load(open(f))
    a = d["output_against"]["contact (time-warped)"]
    ch = a["contact_changes"]
    contact.setdefault(rig, []).append((max(abs(x) for x in a["stance_difference"]),
                                        ch["matched"] / max(ch["predicted"], 1), ch["matched"] / max(ch["truth"], 1)))
print()
print("| contact control, rig | pairs | stance − contact source's, worst | contact changes P / R against it, mean (worst) |")
print("|---|---|---|---|")
for rig, rs in sorted(contact.items()):
    print(f"| {rig} | {len(rs)} | {max(r[0] for r in rs):.3f} | {statistics.mean(r[1] for r in rs):.2f} / "
          f"{statistics.mean(r[2] for r in rs):.2f} ({min(r[1] for r in rs):.2f} / {min(r[2] for r in rs):.2f}) |")
report["contact control"] = {rig: [dict(zip(("stance_difference", "precision", "recall"), r)) for r in rs]
                             for rig, rs in contact.items()}
json.dump(report, open(os.path.join(out, "report.json"), "w"), indent=1)
PY
