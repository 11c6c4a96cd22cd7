"""Model configs: the JSON stored in the model file's `__metadata__["config"]`.

Every architectural choice is a field here; `docs/MODEL.md` explains each one.
"""
import copy

CONFIG_FORMAT_VERSION = 1

# The 21-joint rig of the Bandai-Namco dataset: its BVH joints from `Hips` down (the BVH's
# ground-projected `joint_Root` is dropped; Hips carries the translation), y up.
BANDAI_21 = {
    "names": [
        "Hips", "Spine", "Chest", "Neck", "Head",
        "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
        "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
        "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
        "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
    ],
    "parents": [-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19],
    "mirror": [0, 1, 2, 3, 4, 9, 10, 11, 12, 5, 6, 7, 8, 17, 18, 19, 20, 13, 14, 15, 16],
}

SIZES = {
    # name: (dim, context_dim, heads, groups)
    "tiny": (8, 16, 2, 4),
    "small": (32, 256, 4, 8),
    "base": (64, 256, 4, 8),
    "paper": (128, 1024, 16, 8),
}

CONDITIONING_INPUT = {"none": 0, "audio": 80, "text": 384}

# Variants of a size: `tinyskip` is `tiny` with the level-0 skip and x0-prediction (the
# architecture of the trained models, at the test size).
VARIANTS = {"tinyskip": ("tiny", {"level0_skip": True, "prediction": "sample"})}


def named_config(size: str, conditioning: str, skeleton=None) -> dict:
    """The config of a named size (`tiny`, `small`, `base`, `paper`) for one conditioning kind
    (`none`, `audio`, `text`)."""
    base, extra = VARIANTS.get(size, (size, {}))
    dim, context_dim, heads, groups = SIZES[base]
    skeleton = copy.deepcopy(skeleton or BANDAI_21)
    joints = len(skeleton["parents"])
    cfg = {
        "format_version": CONFIG_FORMAT_VERSION,
        "architecture": "mofusion-unet1d",
        "name": f"{size}-{conditioning}",
        "joints": joints,
        "channels": 3 * joints,
        "dim": dim,
        "mults": [1, 2, 4, 8],
        "kernel": 5,
        "groups": groups,
        "heads": heads,
        "ffn_mult": 4,
        "norm_eps": 1e-5,
        "time_embed_base": 10000.0,
        "fps": 30.0,
        # The frames one denoiser pass covers (the training clip length); longer requests are
        # generated as overlapping windows of this length.
        "window_frames": 120,
        "conditioning": {
            "kind": conditioning,
            "input_dim": CONDITIONING_INPUT[conditioning],
            "context_dim": context_dim if conditioning != "none" else 0,
            # Audio tokens are mel frames: 16 kHz / hop 512 = 31.25 per second.
            "tokens_per_second": 31.25 if conditioning == "audio" else 0.0,
        },
        "audio": {
            "sample_rate": 16000, "n_mels": 80, "n_fft": 2048, "hop": 512, "fmin": 0.0,
            "fmax": 8000.0, "window": "hann", "center": True, "pad_mode": "constant",
            "power": 2.0, "mel_scale": "slaney", "mel_norm": "slaney", "log": "ln(max(x, 1e-10))",
        },
        "text": {"encoder": "all-MiniLM-L6-v2", "max_tokens": 77},
        "diffusion": {
            "steps": 1000, "beta_start": 1e-4, "beta_end": 0.02, "schedule": "linear",
            "prediction": "epsilon", "cond_dropout": 0.1,
        },
        "skeleton": skeleton,
    }
    if extra.get("level0_skip"):
        cfg["level0_skip"] = True
    if "prediction" in extra:
        cfg["diffusion"]["prediction"] = extra["prediction"]
    return cfg
