"""Reference WordPiece ids from Hugging Face `tokenizers` with all-MiniLM-L6-v2's
tokenizer.json (no padding; truncation only at the encoder's 512 positions).

    python export/python/dump_tokens.py --tokenizer DIR/tokenizer.json --out tests/data/text/wordpiece.json
"""
import argparse
import json

from tokenizers import Tokenizer

SENTENCES = [
    "a person walks forward and waves",
    "The dancer spins twice, then jumps!",
    "someone kicks with the left leg",
    "walk happily",
    "A man runs in a circle, stops, and sits down.",
    "She's waving her right hand… slowly.",
    "He didn't stop — he kept running.",
    "“Jump!” she shouted.",
    "¿Qué pasa? ¡Nada!",
    "«Bonjour», dit-il.",
    "Café au lait, naïve façade, résumé.",
    "Crème brûlée in São Paulo and Zürich.",
    "Ångström, jalapeño, Dvořák, Łódź.",
    "ÉCOLE ÉLÉMENTAIRE",
    "Straße und Mädchen",
    "Ελληνικά γράμματα",
    "Русский текст для проверки",
    "中文字符测试",
    "日本語のテキスト",
    "mixed 中文 and English",
    "3.14 is pi, 1,000 is a thousand.",
    "The 2nd step is 90° to the left.",
    "Call 555-1234 at 10:30am.",
    "version v2.0.1-beta",
    "x = (a + b) * c / d",
    "email me at someone@example.com",
    "#hashtag @mention $100 %50 ^caret &and",
    "under_score and back\\slash",
    "a xylophonist plays an ophicleide",
    "supercalifragilisticexpialidocious",
    "pneumonoultramicroscopicsilicovolcanoconiosis",
    "I ❤ dancing 😀🎉",
    "tabs\tand\nnewlines\r\nhere",
    "zero\u200bwidth\u200bspaces",
    "soft\u00adhyphen",
    "multiple     spaces    between",
    "   leading and trailing   ",
    "",
    "!!!",
    "...",
    "a",
    "A",
    "ALL CAPS SHOUTING",
    "CamelCaseWords and snake_case_words",
    "don't won't can't shouldn't",
    "rock'n'roll",
    "the robot turns 180 degrees clockwise",
    "a person does a cartwheel",
    "walking backwards while clapping hands",
    "jumping jacks, squats and lunges",
    "a character crouches, sneaks, then sprints",
    "the avatar bows politely",
    "slow-motion punch",
    "hip-hop dance with a spin at the end",
    "tai chi movements, calm and smooth",
    "a zombie-like walk",
    "ballet: plié, relevé, pirouette",
    "a person waves hello 👋",
    "a" + "h" * 120,
    " ".join(["dance"] * 600),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tokenizer", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    tok = Tokenizer.from_file(args.tokenizer)
    tok.no_padding()
    tok.enable_truncation(512)
    cases = [{"text": s, "ids": tok.encode(s).ids} for s in SENTENCES]
    with open(args.out, "w") as f:
        json.dump({"tokenizer": "all-MiniLM-L6-v2 tokenizer.json via tokenizers", "cases": cases}, f, ensure_ascii=False, indent=0)
    print(f"{args.out}: {len(cases)} sentences")


if __name__ == "__main__":
    main()
