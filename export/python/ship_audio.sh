#!/usr/bin/env bash
# The music model, from train.py's output (--conditioning audio) to models/: the best EMA
# checkpoint as int8 (and f32 for checking), verified against the PyTorch reference at 64, 120
# and 304 frames (t = 17, 500, 999), the loss curve, and the Beat Alignment table.
#
#   bash export/python/ship_audio.sh /work/train/audio
#
# Needs: cargo build --release; PyTorch; beat_music.py's OUT (target/train/music) for the
# held-out tracks.
set -euo pipefail
run=${1:?usage: ship_audio.sh TRAIN_DIR}
cd "$(dirname "$0")/../.."
exe=target/release
mkdir -p models target/ship-audio
$exe/mofusion-export convert "$run/best.pt" --config "$run/config.json" -o target/ship-audio/bandai-audio-f32.safetensors
# plain per-channel int8 fails verify on this model at 304 frames, t = 999 (the final conv's
# output: ε̂ NMSE 2.4e-3 > 5e-4); the first and final convolutions and the time MLP in f16 pass
$exe/mofusion-export convert "$run/best.pt" --config "$run/config.json" -o models/bandai-audio-int8.safetensors --dtype int8 \
  --keep-f16 downs.0.0.blocks.0.block.0.,final_conv.,time_mlp.
python3 export/python/dump_reference.py --checkpoint "$run/best.pt" --config "$run/config.json" --out target/ship-audio/ref
$exe/mofusion-export verify target/ship-audio/bandai-audio-f32.safetensors --reference target/ship-audio/ref | tail -1
$exe/mofusion-export verify models/bandai-audio-int8.safetensors --reference target/ship-audio/ref | grep -E "^(==|PASS|FAIL|DDIM)"
python3 export/python/plot_loss.py "$run/log.csv" models/bandai-audio-loss.png
python3 export/python/audio_card.py --model models/bandai-audio-int8.safetensors --music target/train/music/wav --out target/audio-card | tail -9
ls -l models/
