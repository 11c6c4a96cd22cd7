#!/usr/bin/env bash
# Guest instructions per denoiser step of a model on aarch64, by function, for one kernel set:
# each translated block's count (hot_blocks.c) over a DDIM-6 and a DDIM-2 generation (120
# frames, one thread), their difference / 4 mapped to the binary's symbols.
#
#     benches/qemu/profile.sh MODEL KERNELS [TOP]     # e.g. neon-i8mm, top 12 functions
#
# Needs what count.sh needs, and binutils-aarch64-linux-gnu's nm.
set -euo pipefail
cd "$(dirname "$0")/../.."
model=$1 kernels=$2 top=${3:-12}
exe=target/aarch64-unknown-linux-gnu/release/mofusion
plugin=target/qemu-hot-blocks.so
cc -O2 -shared -fPIC -o "$plugin" benches/qemu/hot_blocks.c
for steps in 2 6; do
  # -d page prints where the binary was loaded (start_code): block addresses are relative to it
  HOT_OUT=target/qemu-hot-$steps.txt MOFUSION_ISA=$kernels qemu-aarch64 -L /usr/aarch64-linux-gnu -d page \
    -plugin "$plugin" "$exe" generate "$model" --frames 120 --steps $steps --threads 1 -q \
    -o target/qemu-profile.npy 2>&1 | awk '/^start_code/ {print $2}' > target/qemu-hot-base.txt
done
aarch64-linux-gnu-nm -C --defined-only "$exe" > target/qemu-hot-symbols.txt
python3 - "$(cat target/qemu-hot-base.txt)" "$top" <<'PY'
import bisect, collections, sys
base, top = int(sys.argv[1], 16), int(sys.argv[2])
syms = sorted((int(a, 16), name) for a, kind, name in
              (l.rstrip("\n").split(" ", 2) for l in open("target/qemu-hot-symbols.txt") if l.count(" ") >= 2)
              if kind in "tTwW")
starts = [a for a, _ in syms]
def per_function(path):
    c = collections.Counter()
    for line in open(path):
        va, n = line.split()
        off = int(va, 16) - base
        i = bisect.bisect_right(starts, off) - 1
        c[syms[i][1] if i >= 0 and 0 <= off < 1 << 28 else "(libc, ld.so)"] += int(n)
    return c
two, six = per_function("target/qemu-hot-2.txt"), per_function("target/qemu-hot-6.txt")
step = {k: (six[k] - two[k]) / 4 for k in six}
total = sum(step.values())
print(f"{total / 1e6:.1f} M instructions per step")
for name, n in sorted(step.items(), key=lambda kv: -kv[1])[:top]:
    print(f"{n / 1e6:8.2f} M {100 * n / total:5.1f} %  {name[:100]}")
PY
