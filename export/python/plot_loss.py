"""The loss curve of a training run (OUT/log.csv of train.py) as a PNG for the model card.

    python export/python/plot_loss.py /work/train/text/log.csv models/bandai-text-loss.png
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(log, out):
    rows = list(csv.DictReader(open(log)))
    step = [int(r["step"]) for r in rows]
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    ax.plot(step, [float(r["l_da"]) for r in rows], label="training L_da (x0, normalised)", color="#888")
    ax.plot(step, [float(r["val"]) for r in rows], label="held-out L_da, all t", color="black")
    for key, colour in (("val_t0", "#1f77b4"), ("val_t250", "#2ca02c"), ("val_t500", "#ff7f0e"), ("val_t750", "#d62728")):
        lo = key[5:]
        ax.plot(step, [float(r[key]) for r in rows], label=f"held-out, t in [{lo}, {int(lo) + 250})", color=colour, lw=1)
    ax.set_xlabel("step (batch 16)")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    name = os.path.basename(out).replace("-loss.png", "")
    ax.set_title(f"{name}: {rows[-1]['minutes']} min of training on this machine's CPU")
    fig.tight_layout()
    fig.savefig(out)


if __name__ == "__main__":
    main(*sys.argv[1:3])
