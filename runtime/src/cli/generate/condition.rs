//! What `generate` asks for: the condition (a prompt, music, features or none), the length,
//! and the known parts.

use super::GenerateArgs;
use crate::cli::Failure;
use mofusion::io::audio;
use mofusion::{Condition, KnownMotion, Model, Request};

/// The request's condition: `--condition`'s array, the music's log-mel, a prompt of the bank,
/// `--text` through `--text-encoder` (its features into `computed`), or for a text model given
/// none of these the null condition condition dropout trained (zero features in `computed`;
/// every token embeds alike, so one token stands for any number), which takes guidance 1.
pub(super) fn condition<'a>(
    a: &GenerateArgs,
    model: &'a Model,
    music: Option<&'a Music>,
    file: Option<&'a (Vec<usize>, Vec<f32>)>,
    computed: &'a mut Vec<f32>,
    guidance: &mut f32,
) -> Result<Condition<'a>, Failure> {
    let kind = model.core_config().conditioning.kind;
    let mut condition = Condition::None;
    if let Some((shape, values)) = file {
        if shape.len() != 2 {
            return Err(format!("--condition: shape {shape:?}, expected [tokens, features]").into());
        }
        condition = match kind {
            mofusion_core::Conditioning::Audio => Condition::Audio { mel: values, tokens: shape[0] },
            mofusion_core::Conditioning::Text => Condition::Text { features: values, tokens: shape[0], mask: None },
            mofusion_core::Conditioning::None => return Err("--condition: this model has no conditioning".into()),
        };
    }
    if let Some((mel, tokens, _)) = music {
        condition = Condition::Audio { mel, tokens: *tokens };
    }
    match (&a.prompt, &a.text, &a.text_encoder) {
        (Some(name), _, _) => {
            let (features, tokens) = model.prompt(name).map_err(|e| e.to_string())?;
            condition = Condition::Text { features, tokens, mask: None };
        }
        (None, Some(text), Some(path)) => {
            let enc =
                mofusion::model::text_encoder::TextModel::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let (f, tokens, cut) = enc.encode_text(mofusion::Threaded::global(), text).map_err(|e| e.to_string())?;
            if cut {
                eprintln!("warning: the text was cut at the encoder's {} tokens", enc.core_config().max_positions);
            }
            *computed = f;
            condition = Condition::Text { features: computed, tokens, mask: None };
        }
        _ if file.is_none() && kind == mofusion_core::Conditioning::Text => {
            if a.guidance.is_some_and(|g| g != 1.0) {
                return Err("--guidance needs a condition (--prompt, --text or --condition)".into());
            }
            *guidance = 1.0;
            computed.resize(model.core_config().conditioning.input_dim, 0.0);
            condition = Condition::Text { features: computed, tokens: 1, mask: None };
            if !a.quiet {
                eprintln!("no prompt: sampling the unconditional model (the null condition)");
            }
        }
        _ => {}
    }
    Ok(condition)
}

/// Log-mel frames `[tokens, n_mels]`, their count and the music's length in seconds.
pub(super) type Music = (Vec<f32>, usize, f64);

/// Known positions `[frames, joints, 3]` and their mask `[frames, joints]`.
pub(super) type Known = (Vec<f32>, Vec<bool>);

/// The music of `--music`, as log-mel frames, their count and its length in seconds.
pub(super) fn music_of(a: &GenerateArgs, model: &Model) -> Result<Option<Music>, Failure> {
    let Some(p) = &a.music else { return Ok(None) };
    if model.core_config().conditioning.kind != mofusion_core::Conditioning::Audio {
        return Err("--music: this model is not conditioned on audio".into());
    }
    let audio = audio::decode_file(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let seconds = audio.samples.len() as f64 / audio.sample_rate as f64;
    let (mel, tokens) =
        audio::log_mel(&audio, model.core_config().audio).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(Some((mel, tokens, seconds)))
}

/// Frames of the request: `--frames`, `--seconds`, or the music's length.
pub(super) fn length(a: &GenerateArgs, music: Option<&Music>, fps: f64) -> Result<usize, Failure> {
    Ok(match (a.frames, a.seconds, music) {
        (Some(f), _, _) => f,
        (None, Some(s), _) if s.is_finite() && s > 0.0 => Request::frames_for(s, fps),
        (None, Some(s), _) => return Err(format!("--seconds {s}: must be a positive number").into()),
        (None, None, Some((_, _, seconds))) => ((seconds * fps).floor() as usize).max(1),
        (None, None, None) => return Err("give the length with --seconds or --frames".into()),
    })
}

/// `--known` and the mask its `--forecast`, `--keyframes` or `--joints` make, every index
/// checked against the motion.
pub(super) fn known_parts(
    a: &GenerateArgs,
    skeleton: &mofusion::model::config::Skeleton,
    fps: f64,
    frames: usize,
    joints: usize,
) -> Result<Option<Known>, Failure> {
    let Some(path) = &a.known else { return Ok(None) };
    let positions =
        mofusion::io::motion::read(path, skeleton, fps, a.bvh_units).map_err(|e| format!("--known: {e}"))?;
    if positions.len() != frames * joints * 3 {
        return Err(format!(
            "--known: {} frames, the motion is {frames} (give --frames {} or a matching --seconds)",
            positions.len() / (joints * 3),
            positions.len() / (joints * 3)
        )
        .into());
    }
    if let Some(&f) = a.keyframes.iter().find(|&&f| f >= frames) {
        return Err(format!("--keyframes {f}: the motion has frames 0..{frames} ({frames} frames)").into());
    }
    if let Some(&j) = a.joints.iter().find(|&&j| j >= joints) {
        return Err(format!("--joints {j}: the model has joints 0..{joints} ({joints} joints)").into());
    }
    if let Some(n) = a.forecast.filter(|&n| n > frames) {
        return Err(format!("--forecast {n}: more seed frames than the motion's {frames}").into());
    }
    let mask = match (a.forecast, a.keyframes.is_empty(), a.joints.is_empty()) {
        (Some(k), true, true) => KnownMotion::forecast_mask(frames, joints, k),
        (None, false, true) => KnownMotion::inbetween_mask(frames, joints, &a.keyframes),
        (None, true, false) => KnownMotion::joint_mask(frames, joints, &a.joints),
        _ => return Err("--known takes exactly one of --forecast, --keyframes, --joints".into()),
    };
    Ok(Some((positions, mask)))
}
