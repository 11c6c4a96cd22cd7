"""Token features of every Bandai sentence, made by the project's own text encoder
(`mofusion-export prompt-bank`, all-MiniLM-L6-v2 converted by `mofusion-export text-encoder`),
for training the text model.

    python export/python/text_features.py --data ../shared/data/bandai-namco-1/data \
        --text-encoder target/minilm.safetensors --out target/train/text-features.safetensors

Writes OUT (`prompt_bank.i` [tokens, 384] f32) and OUT with `.json` (the sentence of each i),
and OUT with `-canonical.txt` (phrasing 0 of each content × style in the data: the prompt bank
the shipped model stores).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.bandai_text import MIRRORED_CONTENT, sentences  # noqa: E402
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--data", required=True, help="folders of BVH files, comma-separated")
    p.add_argument("--text-encoder", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--model", default=os.path.join(ROOT, "tests/data/reference/tiny-text.safetensors"),
                   help="any text model with 384 input features (the bank is read back, the model unused)")
    p.add_argument("--exe", default=os.path.join(ROOT, "target/release/mofusion-export"))
    a = p.parse_args()
    clips = [c for folder in a.data.split(",") for c in load_bvh_folder(folder, BANDAI_21["names"], 30.0)]
    pairs = sorted({(c["content"], c["style"]) for c in clips})
    pairs += sorted({(MIRRORED_CONTENT[c], s) for c, s in pairs if c in MIRRORED_CONTENT} - set(pairs))
    everything = sorted({s for c, st in pairs for s in sentences(c, st)})
    canonical = sorted({sentences(c, st)[0] for c, st in pairs})
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        prompts = os.path.join(tmp, "prompts.txt")
        with open(prompts, "w") as f:
            f.write("\n".join(everything) + "\n")
        bank = os.path.join(tmp, "bank.safetensors")
        subprocess.run([a.exe, "prompt-bank", a.model, "--text-encoder", a.text_encoder,
                        "--prompts", prompts, "-o", bank], check=True)
        from safetensors.torch import load_file, save_file

        tensors = load_file(bank)
        save_file({k: v.contiguous() for k, v in tensors.items() if k.startswith("prompt_bank.")}, a.out)
    base = a.out[: -len(".safetensors")]
    with open(base + ".json", "w") as f:
        json.dump(everything, f)
    with open(base + "-canonical.txt", "w") as f:
        f.write("\n".join(canonical) + "\n")
    print(f"{len(everything)} sentences ({len(canonical)} canonical) -> {a.out}")


if __name__ == "__main__":
    main()
