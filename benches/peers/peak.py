"""The machine's f32 peak as docs/PERFORMANCE.md states it: a 2048² sgemm in PyTorch (MKL/oneDNN),
median of 10, on 1 and 2 threads.

    python benches/peers/peak.py
"""
import statistics
import time

import torch

N = 2048
a, b = torch.randn(N, N), torch.randn(N, N)
for threads in (1, 2):
    torch.set_num_threads(threads)
    for _ in range(3):
        a @ b
    times = []
    for _ in range(10):
        t0 = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t0)
    print(f"{threads} thread(s): {2 * N**3 / statistics.median(times) / 1e9:.1f} GFLOP/s")
