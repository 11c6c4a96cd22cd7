#!/usr/bin/env bash
# Guest instructions per denoiser step of a model on aarch64, per kernel set, counted under
# qemu-aarch64 by insn_count.c: (count of a DDIM-6 generation − count of a DDIM-2 one) / 4 at
# 120 frames and one thread, so loading, packing and writing cancel out.
#
#     benches/qemu/count.sh MODEL [KERNELS...]      # default kernels: portable neon
#
# Needs the aarch64 build (`cargo build --release -p mofusion-runtime --target
# aarch64-unknown-linux-gnu`), qemu-user and a C compiler for the plugin.
set -euo pipefail
cd "$(dirname "$0")/../.."
model=$1
shift
if [ $# -gt 0 ]; then kernels=("$@"); else kernels=(portable neon); fi
exe=target/aarch64-unknown-linux-gnu/release/mofusion
plugin=target/qemu-insn-count.so
cc -O2 -shared -fPIC -o "$plugin" benches/qemu/insn_count.c
count() { # kernels steps
  MOFUSION_ISA=$1 qemu-aarch64 -L /usr/aarch64-linux-gnu -plugin "$plugin" -d plugin "$exe" generate "$model" \
    --frames 120 --steps "$2" --threads 1 -q -o "target/qemu-count-$1.npy" 2>&1 | awk '/^instructions/ {print $2}'
}
for k in "${kernels[@]}"; do
  a=$(count "$k" 2)
  b=$(count "$k" 6)
  echo "$model kernels $k: $(( (b - a) / 4 )) instructions per step"
done
