#!/usr/bin/env bash
# The trained text model, from train.py's output to models/: convert the best EMA checkpoint
# to int8 (and f32 for checking), store the prompt bank of every Bandai sentence, verify the
# int8 file against the PyTorch reference at 64, 120 and 304 frames (t = 17, 500, 999), plot
# the loss curve.
#
#   bash export/python/ship_model.sh /work/train/text
#
# Needs: cargo build --release; target/minilm.safetensors (the README's text-encoder command);
# target/train/text-features-canonical.txt (text_features.py); PyTorch for the reference.
set -euo pipefail
run=${1:?usage: ship_model.sh TRAIN_DIR}
cd "$(dirname "$0")/../.."
exe=target/release
mkdir -p models target/ship
$exe/mofusion-export convert "$run/best.pt" --config "$run/config.json" -o target/ship/bandai-text-f32.safetensors
$exe/mofusion-export convert "$run/best.pt" --config "$run/config.json" -o target/ship/bandai-text-int8-nobank.safetensors --dtype int8
$exe/mofusion-export prompt-bank target/ship/bandai-text-int8-nobank.safetensors --text-encoder target/minilm.safetensors \
  --prompts target/train/text-features-canonical.txt -o models/bandai-text-int8.safetensors
# the f32 file with the same bank, for comparing the int8 model's motion with f32's (not shipped)
$exe/mofusion-export prompt-bank target/ship/bandai-text-f32.safetensors --text-encoder target/minilm.safetensors \
  --prompts target/train/text-features-canonical.txt -o target/ship/bandai-text-f32-bank.safetensors
# the three cases 64, 120, 304 frames at t = 17, 500, 999 (dump_reference.py TIMESTEPS)
python3 export/python/dump_reference.py --checkpoint "$run/best.pt" --config "$run/config.json" --out target/ship/ref
$exe/mofusion-export verify target/ship/bandai-text-f32.safetensors --reference target/ship/ref | tail -1
$exe/mofusion-export verify models/bandai-text-int8.safetensors --reference target/ship/ref | tail -1
python3 export/python/plot_loss.py "$run/log.csv" models/bandai-text-loss.png
ls -l models/
