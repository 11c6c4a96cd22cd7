#!/usr/bin/env bash
# A candidate text model against the shipped one, prompt by prompt, as its card's table:
# int8 model file with the prompt bank made from RUN/best.pt, then for each prompt
# `mofusion generate MODEL --prompt "a person P" --seconds 4 --seed 1 --foot-lock` and
# `mofusion eval` (DDIM-20, the feet locked as a robot or BVH output has them).
#
#   bash export/python/candidate_table.sh RUN_DIR [OUT_DIR]
#
# Needs: cargo build --release; target/minilm.safetensors and
# target/train/text-features-canonical.txt (as ship_model.sh).
set -euo pipefail
run=${1:?usage: candidate_table.sh RUN_DIR [OUT_DIR]}
out=${2:-target/candidate}
cd "$(dirname "$0")/../.."
exe=target/release
mkdir -p "$out"
$exe/mofusion-export convert "$run/best.pt" --config "$run/config.json" -o "$out/nobank.safetensors" --dtype int8 >/dev/null
$exe/mofusion-export prompt-bank "$out/nobank.safetensors" --text-encoder target/minilm.safetensors \
  --prompts target/train/text-features-canonical.txt -o "$out/candidate-int8.safetensors" >/dev/null
echo "| prompt | bone std mm (shipped → candidate) | worst bone's length error mm | foot slide cm/step | jitter m/s³ (root) | speed m/s | lean ° | hand lift m |"
echo "|---|---|---|---|---|---|---|---|"
for p in "walks happily" "runs normally" "bows normally" "dashes forward normally" \
         "waves goodbye with one hand normally" "kicks normally"; do
  row=()
  for m in models/bandai-text-int8.safetensors "$out/candidate-int8.safetensors"; do
    $exe/mofusion generate "$m" --prompt "a person $p" --seconds 4 --seed 1 --foot-lock -q -o "$out/m.npy" >/dev/null
    row+=("$($exe/mofusion eval "$out/m.npy" --model "$m" --json | python3 -c '
import json, sys
m = json.load(sys.stdin)["motions"][0]
f = lambda k, d=2: "–" if m[k] is None else f"{m[k]:.{d}f}"
steps = m["contact_steps"]
jit = "%.0f (%.0f)" % (m["jitter_m_s3"], m["jitter_root_m_s3"])
print("|".join([f("bone_std_mm"), f("bone_error_worst_mm", 1), f("foot_slide_cm") if steps else "0 steps", jit,
                f("speed_m_s"), f("lean_deg", 1), f("hand_lift_m")]))')")
  done
  IFS='|' read -r -a a <<< "${row[0]}"
  IFS='|' read -r -a b <<< "${row[1]}"
  line="| $p"
  for i in 0 1 2 3 4 5 6; do line+=" | ${a[$i]} → ${b[$i]}"; done
  echo "$line |"
done
