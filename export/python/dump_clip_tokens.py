"""Reference CLIP BPE ids from open_clip's SimpleTokenizer (its bundled
bpe_simple_vocab_16e6.txt.gz), on the WordPiece sentences plus CLIP-specific ones.

    python export/python/dump_clip_tokens.py --out tests/data/text/clip-bpe.json

Also writes the merges the vocabulary uses (the header and the first 48894 lines) with
`--merges tests/data/text/clip-merges.txt`.
"""
import argparse
import gzip
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dump_tokens import SENTENCES  # noqa: E402

EXTRA = [
    "IT'S a dancer's move, we'll see, they'd go, I'm in, you've done",
    "rock&amp;roll &lt;3 &#39;quoted&#39;",
    "don’t “curly” quotes",
    "ＦＵＬＬＷＩＤＴＨ text",
    "the ﬁnal ﬂip",
    "numbers 12345 and 3.5",
    "!'s and ?'t",
    # the issue-14 panic: an entity window ending inside a character
    "dance to rock & roll, café style",
    "&é; à&amp;",
]


def main():
    from open_clip.tokenizer import SimpleTokenizer, default_bpe

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--merges")
    args = ap.parse_args()
    tok = SimpleTokenizer()
    cases = []
    for s in SENTENCES + EXTRA:
        ids = [tok.sot_token_id] + tok.encode(s) + [tok.eot_token_id]
        if len(ids) > 77:
            ids = ids[:77]
            ids[-1] = tok.eot_token_id
        cases.append({"text": s, "ids": ids})
    with open(args.out, "w") as f:
        json.dump({"tokenizer": "open_clip SimpleTokenizer", "cases": cases}, f, ensure_ascii=False, indent=0)
    if args.merges:
        lines = gzip.open(default_bpe()).read().decode("utf-8").split("\n")[: 49152 - 256 - 2 + 1]
        open(args.merges, "w").write("\n".join(lines) + "\n")
    print(f"{args.out}: {len(cases)} sentences")


if __name__ == "__main__":
    main()
