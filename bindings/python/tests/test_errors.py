"""The bad inputs of the CLI's tests raise the matching typed exceptions, with the runtime's
message, and leave no file behind."""

import numpy as np
import pytest

import mofusion
from conftest import AUDIO, SHIPPED, TINY

NONE, TINY_AUDIO = TINY / "tiny-none.safetensors", TINY / "tiny-audio.safetensors"


@pytest.mark.parametrize(
    "model,kwargs,error,message",
    [
        (NONE, dict(frames=16, steps=0), mofusion.RequestError, "request `steps`: must be in 1..=T"),
        (NONE, dict(frames=16, eta=-1), mofusion.RequestError, "request `eta`: must be in 0..=1"),
        (NONE, dict(seconds=-2), mofusion.RequestError, "seconds=-2: must be a positive number"),
        (NONE, dict(seconds=0), mofusion.RequestError, "seconds=0: must be a positive number"),
        (NONE, dict(), mofusion.RequestError, "give the length with seconds= or frames="),
        (TINY_AUDIO, dict(frames=16), mofusion.RequestError,
         "request `condition`: this model takes a condition of kind `audio`"),
        (SHIPPED, dict(seconds=700, steps=1), mofusion.RequestError,
         "21000 frames requested, the generator allows at most 18000"),
        (SHIPPED, dict(prompt="a person flies", seconds=1), mofusion.PromptError,
         "unknown prompt `a person flies`; the prompt bank holds: "),
        (SHIPPED, dict(music="song.wav", seconds=1), mofusion.RequestError,
         "music: this model is not conditioned on audio"),
        (SHIPPED, dict(seconds=1, guidance=2.5), mofusion.RequestError, "guidance needs a condition"),
        (SHIPPED, dict(seconds=1, spacing="evenly"), mofusion.RequestError, 'spacing="evenly"'),
        (SHIPPED, dict(frames=30, known=np.zeros((29, 21, 3)), mask=np.ones((30, 21))), mofusion.RequestError,
         "known: shape [29, 21, 3], expected [30, 21, 3]"),
        (SHIPPED, dict(frames=30, known=np.zeros((30, 21, 3))), mofusion.RequestError,
         "known= and mask= go together"),
        (SHIPPED, dict(prompt="a person walks happily", text="walk", seconds=1), mofusion.RequestError,
         "give one of prompt, text, condition, music"),
        (SHIPPED, dict(text="a person walks", seconds=1), mofusion.RequestError, "text= needs text_encoder="),
    ],
)
def test_bad_requests_raise_the_runtimes_message(model, kwargs, error, message):
    m = mofusion.Model.load(model, threads=1)
    with pytest.raises(error) as e:
        m.generate(**kwargs)
    assert message in str(e.value)
    assert isinstance(e.value, mofusion.MofusionError) and isinstance(e.value, ValueError if error is not
                                                                       mofusion.PromptError else LookupError)


def test_a_missing_or_truncated_model_file_raises_model_error(tmp_path):
    with pytest.raises(mofusion.ModelError, match="missing.safetensors: "):
        mofusion.Model.load("missing.safetensors")
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(NONE.read_bytes()[:1000])
    with pytest.raises(mofusion.ModelError, match="truncated"):
        mofusion.Model.load(cut)
    with pytest.raises(mofusion.ModelError):
        mofusion.Model.from_bytes(b"not a model")
    with pytest.raises(mofusion.RequestError, match="threads=0: must be in 1..=256"):
        mofusion.Model.load(NONE, threads=0)


def test_music_that_cannot_be_used_raises_input_error(tmp_path):
    audio = mofusion.Model.load(AUDIO, threads=1)
    with pytest.raises(mofusion.InputError, match="music nope.wav: "):
        audio.generate(music="nope.wav")
    samples = np.zeros(44100, dtype=np.float32)
    samples[100] = np.nan
    with pytest.raises(mofusion.InputError, match="NaN or infinite sample at 100"):
        audio.generate(music=samples, sample_rate=44100)
    with pytest.raises(mofusion.RequestError, match="music as samples needs sample_rate"):
        audio.generate(music=samples)


def test_outputs_that_cannot_be_written_raise_output_error_and_leave_nothing(tmp_path):
    m = mofusion.Model.load(NONE, threads=1).generate(frames=8, steps=1)
    for path, message in [
        (tmp_path / "m.mp3", "must end in .npy, .json, .csv, .bvh"),
        ("/nonexistent-dir/m.npy", "does not exist"),
        ("/proc/m.npy", "cannot write /proc/m.npy"),
    ]:
        with pytest.raises(mofusion.OutputError, match=message):
            m.write(path)
    with pytest.raises(mofusion.OutputError, match="a BVH file must end in .bvh"):
        mofusion.write_bvh(m, tmp_path / "m.npy")
    assert list(tmp_path.iterdir()) == []


def test_retargeting_refusals(shipped, tmp_path):
    m = shipped.generate(seconds=1, steps=2)
    with pytest.raises(mofusion.InputError, match="nope.urdf"):
        mofusion.retarget(m, str(tmp_path / "nope.urdf"))
    with pytest.raises(mofusion.RobotError, match="must be in 1..=1000 Hz"):
        mofusion.retarget(m, "g1", rate=0)
    with pytest.raises(mofusion.InputError, match="positions: shape \\[30, 20, 3\\], expected \\[frames, 21, 3\\]"):
        shipped.motion(np.zeros((30, 20, 3)))
