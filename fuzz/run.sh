#!/usr/bin/env bash
# Fuzz every target (or those listed) for SECONDS each (default 120), seeded from the test
# data; a crash lands in fuzz/artifacts/<target>/ (commit it under tests/data/ as a regression
# input).
#     cargo install cargo-fuzz && bash fuzz/run.sh 300 ["audio npy"]
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-120}"
seed() { mkdir -p "corpus/$1"; shift_target="$1"; shift; cp "$@" "corpus/$shift_target/"; }
seed model_file ../tests/data/reference/tiny-text.safetensors ../tests/data/reference/tiny-none.safetensors
seed bvh ../tests/data/bvh/orders.bvh
seed npy ../tests/data/bvh/orders-positions.npy ../tests/data/bvh/orders-30fps-m.npy
seed audio ../tests/data/audio-files/click.wav ../tests/data/audio-files/click-adpcm.wav \
  ../tests/data/audio-files/tone-44k.mp3 ../tests/data/audio-files/tone-44k.ogg ../tests/data/audio-files/tone-44k.flac
seed robot ../robots/unitree_g1/g1_29dof_rev_1_0.urdf ../robots/unitree_h1/h1.urdf
seed checkpoint ../tests/data/checkpoints/plain.pt ../tests/data/checkpoints/nested.pt \
  ../tests/data/checkpoints/f16.pt ../tests/data/checkpoints/small-storage.pt ../tests/data/checkpoints/verify-f32.safetensors
mkdir -p corpus/gzip && printf "[PAD]\n[UNK]\nwalk\n##s\n" | gzip -9 > corpus/gzip/vocab.txt.gz && printf "walk\n" > corpus/gzip/plain.txt
mkdir -p corpus/tokenizers && echo "dance to rock & roll, café style" > corpus/tokenizers/a.txt
mkdir -p corpus/pickle && python3 -c "
import zipfile
z = zipfile.ZipFile('../tests/data/checkpoints/plain.pt')
n = [x for x in z.namelist() if x.endswith('data.pkl')][0]
open('corpus/pickle/plain.pkl', 'wb').write(z.read(n))"
mkdir -p corpus/c_request && printf "\x07\0\0\0\x40\0\0\0" > corpus/c_request/a
# text-encoder files: the tiny BERT converted with a vocabulary of its embedding's size
mkdir -p corpus/text_encoder
python3 -c "
print('\\n'.join(['[PAD]', '[UNK]', '[CLS]', '[SEP]', '[MASK]'] + ['walk', 'wave', '##s', 'a', 'person'] + ['t%d' % i for i in range(990)]))" > corpus/vocab.txt
(cd .. && cargo build -q --release -p mofusion-export && ./target/release/mofusion-export text-encoder \
  tests/data/text/tiny-bert.safetensors --arch bert --heads 4 --vocab fuzz/corpus/vocab.txt -o fuzz/corpus/text_encoder/bert.safetensors)
mkdir -p corpus/rename_rules && printf "# from the training repo\nnet.unet. -> \nmid.attn -> mid_attn\n" > corpus/rename_rules/a
# targets list (default: all); each keeps going past a crash (-fork=1 -ignore_crashes=1: the
# known upstream symphonia overflows would otherwise end the audio run at once), every crash
# written to artifacts/<target>/
targets="${2:-model_file pickle checkpoint bvh npy audio tokenizers gzip c_request text_encoder rename_rules robot}"
for t in $targets; do
  echo "== $t for $seconds s"
  cargo +nightly fuzz run "$t" "corpus/$t" -- -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=10 \
    -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 2>&1 \
    | grep -E "^#[0-9]+: cov|^INFO: fuzzed|crash-|timeout-|oom-" | tail -4 || true
done
