"""The training data pipeline: random windows of the clips (content-balanced, mirrored, with
their sentences) and the conditions they are paired with (text features, music mel frames),
batched with condition dropout. See train.py.
"""
import json
import math
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.bandai_text import MIRRORED_CONTENT, sentences  # noqa: E402
from mofusion_ref import representation  # noqa: E402
from mofusion_ref.data import canonical, mirror, to_channels  # noqa: E402


class Windows:
    """Random training windows [window, C] in normalised channels, with their condition."""

    def __init__(self, clips, window, skeleton, rng, texts=None, contacts=None, balance=0.0):
        """`texts`: text features by sentence, or [`MusicFeatures`] (then the condition of a
        window is its clip's music over the window's time). `contacts`: the contact joints'
        indices for `root-velocity` channels (each clip then has its labels, "contacts"), or
        None for `root-positions`. `balance` α: a window's chance is divided by its content's
        window count to the power α — 0 draws every window start alike, so a content is seen as
        often as it was recorded (dataset-2's ten contents outnumber dataset-1's dash 100 to 1);
        1 draws every content alike."""
        self.clips, self.window, self.rng, self.texts = clips, window, rng, texts
        names = skeleton["names"]
        self.lh, self.rh = names.index("UpperLeg_L"), names.index("UpperLeg_R")
        self.mirror_map = skeleton["mirror"]
        self.contacts = contacts
        if contacts is not None:
            # a mirrored window's contact columns follow its joints
            self.contact_mirror = [contacts.index(self.mirror_map[j]) for j in contacts]
        lengths = np.array([max(len(c["positions"]) - window + 1, 1) for c in clips], float)
        totals = {}
        for c, n in zip(clips, lengths):
            totals[c["content"]] = totals.get(c["content"], 0.0) + n
        weights = lengths / np.array([totals[c["content"]] for c in clips]) ** balance
        self.weights = weights / weights.sum()

    def content_shares(self):
        """{content: the chance that a drawn window is of it}."""
        out = {}
        for c, w in zip(self.clips, self.weights):
            out[c["content"]] = out.get(c["content"], 0.0) + float(w)
        return out

    def window_of(self, clip, start, mirrored):
        pos = clip["positions"][start:start + self.window]
        if len(pos) < self.window:  # a short clip holds its last pose
            pos = np.concatenate([pos, np.repeat(pos[-1:], self.window - len(pos), 0)])
        if self.contacts is not None:
            con = clip["contacts"][start:start + self.window]
            if len(con) < self.window:
                con = np.concatenate([con, np.repeat(con[-1:], self.window - len(con), 0)])
            end = start + self.window
            nxt = clip["positions"][end] if end < len(clip["positions"]) else None
            if mirrored:
                pos, con = mirror(pos, self.mirror_map), con[:, self.contact_mirror]
                nxt = None if nxt is None else mirror(nxt[None], self.mirror_map)[0]
            return representation.encode(pos, con, self.lh, self.rh, nxt)
        w = canonical(pos, self.lh, self.rh)
        if mirrored:
            w = mirror(w, self.mirror_map)
        return to_channels(w)

    def draw(self):
        i = self.rng.choice(len(self.clips), p=self.weights)
        clip = self.clips[i]
        start = self.rng.integers(0, max(len(clip["positions"]) - self.window, 0) + 1)
        mirrored = bool(self.rng.integers(0, 2))
        content = clip["content"]
        if mirrored:
            content = MIRRORED_CONTENT.get(content, content)
        sentence = None
        if isinstance(self.texts, MusicFeatures):
            arrangement = self.texts.arrangements[self.rng.integers(0, len(self.texts.arrangements))]
            sentence = self.texts.key(clip["name"], arrangement, start, self.window)
        elif self.texts is not None:
            options = sentences(content, clip["style"])
            sentence = options[self.rng.integers(0, len(options))]
        return self.window_of(clip, start, mirrored), sentence


class MusicFeatures:
    """Log-mel frames of each clip's music (beat_music.py), looked up by (CLIP#ARRANGEMENT,
    first token, end token): the tokens of a window from frame `start`, as the runtime's
    generator picks them (Config::token_at, tokens_covering; 31.25 tokens/s at 30 fps)."""

    RATE = 31.25

    def __init__(self, path):
        from safetensors.torch import load_file

        tensors = load_file(path)
        with open(path[: -len(".safetensors")] + ".json") as f:
            names = json.load(f)
        self.mel = {n: tensors[f"prompt_bank.{i}"].float() for i, n in enumerate(names)}
        self.arrangements = sorted({n.split("#")[1] for n in names})

    def key(self, clip, arrangement, start, window):
        name = f"{clip}#{arrangement}"
        n = self.mel[name].shape[0]
        t0 = min(math.floor(start * self.RATE / 30.0), n - 1)
        t1 = min(max(math.ceil((start + window) * self.RATE / 30.0), t0 + 1), n)
        return (name, t0, t1)

    def __getitem__(self, key):
        name, t0, t1 = key
        return self.mel[name][t0:t1]


def load_features(path):
    from safetensors.torch import load_file

    tensors = load_file(path)
    with open(path[: -len(".safetensors")] + ".json") as f:
        names = json.load(f)
    return {name: tensors[f"prompt_bank.{i}"].float() for i, name in enumerate(names)}


def batch_context(sentences_, features, dropout, gen):
    """Pad the token features of a batch: context [B, k, input_dim], key_mask [B, k]; rows
    dropped with probability `dropout` become zeros (the null condition)."""
    feats = [features[s] for s in sentences_]
    k = max(f.shape[0] for f in feats)
    ctx = torch.zeros(len(feats), k, feats[0].shape[1])
    mask = torch.zeros(len(feats), k, dtype=torch.bool)
    drop = torch.rand(len(feats), generator=gen) < dropout
    for b, f in enumerate(feats):
        mask[b, : f.shape[0]] = True
        if not drop[b]:
            ctx[b, : f.shape[0]] = f
    return ctx, mask
