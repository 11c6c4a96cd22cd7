"""Sentences for the Bandai-Namco clips: each clip's content and style labels in a few
phrasings. Phrasing 0 of each (content, style) is its canonical sentence, the one stored in
the model's prompt bank; training draws any phrasing."""

VERBS = {
    "walk": "walks",
    "run": "runs",
    "dash": "dashes forward",
    "walk-back": "walks backwards",
    "walk-left": "walks to the left",
    "walk-right": "walks to the right",
    "bow": "bows",
    "bye": "waves goodbye with one hand",
    "byebye": "waves goodbye with both hands",
    "guide": "guides someone the way with a hand",
    "respond": "responds to someone",
    "call": "calls someone over",
    "punch": "punches",
    "kick": "kicks",
    "slash": "slashes with a sword",
    "dance-short": "dances",
    # dataset-2
    "walk-turn-left": "walks and turns left",
    "walk-turn-right": "walks and turns right",
    "wave-both-hands": "waves both hands",
    "wave-left-hand": "waves the left hand",
    "wave-right-hand": "waves the right hand",
    "raise-up-both-hands": "raises both hands",
    "raise-up-left-hand": "raises the left hand",
    "raise-up-right-hand": "raises the right hand",
}

# style: (adverbial phrase, adjective phrase for "a … person")
STYLES = {
    "normal": ("normally", "a"),
    "happy": ("happily", "a happy"),
    "sad": ("sadly", "a sad"),
    "angry": ("angrily", "an angry"),
    "proud": ("proudly", "a proud"),
    "not-confident": ("without confidence", "a timid"),
    "masculinity": ("in a masculine way", "a masculine"),
    "feminine": ("in a feminine way", "a feminine"),
    "childish": ("like a child", "a childish"),
    "old": ("like an old person", "an old"),
    "tired": ("wearily", "a tired"),
    "active": ("energetically", "an energetic"),
    "musical": ("like a musical performer", "a theatrical"),
    "giant": ("like a giant", "a giant"),
    "chimpira": ("like a thug", "a thuggish"),
    # dataset-2 (its `normal`, `active` and `feminine` are dataset-1's)
    "elderly": ("like an elderly person", "an elderly"),
    "exhausted": ("exhaustedly", "an exhausted"),
    "masculine": ("in a masculine way", "a masculine"),
    "youthful": ("youthfully", "a youthful"),
}

# Mirroring a clip (augmentation) turns these contents into each other.
_PAIRS = [("walk-left", "walk-right"), ("walk-turn-left", "walk-turn-right"),
          ("wave-left-hand", "wave-right-hand"), ("raise-up-left-hand", "raise-up-right-hand")]
MIRRORED_CONTENT = {**{a: b for a, b in _PAIRS}, **{b: a for a, b in _PAIRS}}


def sentences(content, style):
    """The phrasings of one (content, style); [0] is the canonical one."""
    verb = VERBS[content]
    adverb, adjective = STYLES[style]
    return [
        f"a person {verb} {adverb}",
        f"someone {verb} {adverb}",
        f"{adjective} person {verb}",
    ]
