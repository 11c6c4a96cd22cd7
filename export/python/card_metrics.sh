#!/usr/bin/env bash
# The model card's table: for the held-out clips' sentences (train.py HELD_OUT), generate 4 s
# with the shipped model at each sampler setting, time it, and take `mofusion eval`'s means;
# the real held-out clips' own row comes from eval_reference.py (the same definitions).
#
#   bash export/python/card_metrics.sh models/bandai-text-int8.safetensors [MODEL_F32]
set -euo pipefail
cd "$(dirname "$0")/../.."
exe=target/release/mofusion
out=target/card
mkdir -p $out
mapfile -t prompts < <(python3 - <<'PY'
import sys
sys.path.insert(0, "export/python")
from train import HELD_OUT
from mofusion_ref.bandai_text import sentences
for n in HELD_OUT:
    content, style = n.replace("dataset-1_", "").rsplit("_", 2)[:2]
    print(sentences(content, style)[0])
PY
)
echo "real held-out clips:"
python3 export/python/eval_reference.py --bvh ../shared/data/bandai-namco-1/data --clips $(python3 -c "
import sys; sys.path.insert(0, 'export/python'); from train import HELD_OUT; print(' '.join(HELD_OUT))") | tail -1
for model in "$@"; do
  for steps in 5 10 20 50; do
    files=()
    start=$(date +%s.%N)
    for i in "${!prompts[@]}"; do
      f=$out/$(basename "$model" .safetensors)-ddim$steps-$i.npy
      $exe generate "$model" --prompt "${prompts[$i]}" --seconds 4 --steps $steps --seed $i -q -o "$f" > /dev/null
      files+=("$f")
    done
    end=$(date +%s.%N)
    echo "$(basename "$model") DDIM-$steps: $(echo "($end - $start) / ${#prompts[@]}" | bc -l | cut -c1-5) s per 4 s motion"
    $exe eval --model "$model" "${files[@]}" | tail -1
  done
done
