//! A C request turned into the generator's [`Request`], its condition in the context's
//! buffers (log-mel of PCM, text features) or borrowed (a prompt of the bank, the caller's
//! features).

use super::context::{pcm_input_limit, Inputs};
use super::mofusion_status::*;
use super::{fail, Failure};
use crate::io::resample::Polyphase;
use crate::model::text_encoder::TextModel;
use crate::{Condition, KnownMotion, Request};
use mofusion_core::audio::{LogMel, MelConfig};
use mofusion_core::{Conditioning, Method, Spacing};
use std::ffi::{c_char, CStr};

/// What a request is conditioned on (`mofusion_request::condition`).
pub type mofusion_condition = u32;
/// No condition (an unconditioned model, or a conditioned one's null condition).
pub const MOFUSION_CONDITION_NONE: mofusion_condition = 0;
/// `prompt`: a name of the model's prompt bank.
pub const MOFUSION_CONDITION_PROMPT: mofusion_condition = 1;
/// `text`: UTF-8 text, through the context's text encoder (this path allocates: the
/// tokenizer and the encoder's buffers).
pub const MOFUSION_CONDITION_TEXT: mofusion_condition = 2;
/// `pcm`: mono samples in [−1, 1] at the context's `pcm_sample_rate`, starting with the
/// motion's first frame and lasting at least as long.
pub const MOFUSION_CONDITION_PCM: mofusion_condition = 3;
/// `features`: precomputed condition tokens `[feature_tokens, feature_dim]` (log-mel frames
/// or text-encoder features), borrowed for the call (for a stream: until it ends).
pub const MOFUSION_CONDITION_FEATURES: mofusion_condition = 4;

/// One generation. Start from `mofusion_default_request()` and set what you need.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_request {
    /// Seeds the portable RNG: the same seed and request give the same bits on every CPU.
    pub seed: u64,
    /// Output frames; 0: `seconds` × the model's fps, rounded.
    pub frames: u32,
    /// Output length when `frames` is 0, seconds.
    pub seconds: f32,
    /// DDIM steps (1 to the model's diffusion steps).
    pub steps: u32,
    /// DDIM η (0: deterministic, 1: DDPM-like noise).
    pub eta: f32,
    /// Classifier-free guidance weight (1: none; needs a context made with guidance).
    pub guidance: f32,
    /// `MOFUSION_CONDITION_*`.
    pub condition: mofusion_condition,
    /// `MOFUSION_CONDITION_PROMPT`: the prompt's name (NUL-terminated UTF-8).
    pub prompt: *const c_char,
    /// `MOFUSION_CONDITION_TEXT`: the text (NUL-terminated UTF-8).
    pub text: *const c_char,
    /// `MOFUSION_CONDITION_PCM`: `pcm_len` mono samples.
    pub pcm: *const f32,
    pub pcm_len: usize,
    /// `MOFUSION_CONDITION_FEATURES`: `feature_tokens × feature_dim` floats.
    pub features: *const f32,
    pub feature_tokens: usize,
    /// Known joint positions `[frames, joints, 3]`, metres (NULL: nothing known; needs
    /// `frames` set, which gives the arrays' length); entries the mask leaves unknown are
    /// ignored.
    pub known_positions: *const f32,
    /// Which joints of which frames `known_positions` fixes, `[frames, joints]`, nonzero =
    /// known (with `known_positions`).
    pub known_mask: *const u8,
    /// Give every bone the model skeleton's rest length, keeping its direction, in each frame
    /// written (the model predicts joints one by one, so its bones stretch by millimetres to
    /// centimetres; `mofusion generate --rigid`). Needs a model file with rest offsets.
    pub rigid: bool,
}

/// Seed 0, 5 s, DDIM-20 with η 0, no guidance, no condition, nothing known, bones as made.
#[no_mangle]
pub extern "C" fn mofusion_default_request() -> mofusion_request {
    mofusion_request {
        seed: 0,
        frames: 0,
        seconds: 5.0,
        steps: 20,
        eta: 0.0,
        guidance: 1.0,
        condition: MOFUSION_CONDITION_NONE,
        prompt: std::ptr::null(),
        text: std::ptr::null(),
        pcm: std::ptr::null(),
        pcm_len: 0,
        features: std::ptr::null(),
        feature_tokens: 0,
        known_positions: std::ptr::null(),
        known_mask: std::ptr::null(),
        rigid: false,
    }
}

/// [`mofusion_default_request`] with the sampler `model` recommends (its file's `sampler`:
/// steps, η, guidance; DDIM-20, η 0, no guidance when the file has none) into `*out`.
/// Guidance above 1 needs a context made with `guidance` set.
///
/// # Safety
/// `model` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_default_request(
    model: *const super::model::mofusion_model,
    out: *mut mofusion_request,
) -> super::mofusion_status {
    super::guard(|| {
        let m = &super::non_null(model, "model")?.model;
        let out = super::non_null_mut(out, "out")?;
        let advice = m.config.sampler();
        *out = mofusion_request {
            steps: advice.steps,
            eta: advice.eta,
            guidance: advice.guidance,
            ..mofusion_default_request()
        };
        Ok(())
    })
}

/// A NUL-terminated UTF-8 string field.
unsafe fn text_field<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return fail(MOFUSION_ERROR_NULL_POINTER, format!("`{what}` is NULL"));
    }
    match CStr::from_ptr(p).to_str() {
        Ok(s) => Ok(s),
        Err(_) => fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("`{what}` is not UTF-8")),
    }
}

/// `len` floats at `p`, or the null-pointer failure.
unsafe fn floats<'a>(p: *const f32, len: usize, what: &str) -> Result<&'a [f32], Failure> {
    if p.is_null() {
        return fail(MOFUSION_ERROR_NULL_POINTER, format!("`{what}` is NULL"));
    }
    if len > isize::MAX as usize / 4 {
        return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("`{what}`: {len} floats is more than memory holds"));
    }
    Ok(std::slice::from_raw_parts(p, len))
}

impl Inputs {
    /// Refuses `rigid` for a model file without rest offsets (before anything is generated).
    pub fn check_rigid(&self, r: &mofusion_request) -> Result<(), Failure> {
        let sk = &self.model.config.file.skeleton;
        if r.rigid && sk.offsets.len() != sk.parents.len() {
            return fail(
                MOFUSION_ERROR_INVALID_ARGUMENT,
                "rigid: this model file has no rest offsets (re-export it to store them)",
            );
        }
        Ok(())
    }

    /// `positions` (`[frames, joints, 3]`) with every bone at the skeleton's rest length
    /// ([`Inputs::check_rigid`] passed).
    pub fn make_rigid(&self, positions: &mut [f32]) -> Result<(), Failure> {
        let sk = &self.model.config.file.skeleton;
        mofusion_core::motion::rigid_bones(positions, sk.parents.len(), &sk.parents, &sk.offsets)
            .or_else(|e| fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("rigid: {e}")))
    }

    /// The frames `r` asks for, within the context's plan.
    pub fn frames(&self, r: &mofusion_request) -> Result<usize, Failure> {
        let fps = self.model.core_config().fps;
        let frames = if r.frames > 0 {
            r.frames as usize
        } else if r.seconds.is_finite() && r.seconds > 0.0 {
            Request::frames_for(r.seconds as f64, fps).max(1)
        } else {
            return fail(
                MOFUSION_ERROR_INVALID_ARGUMENT,
                format!("seconds {}: give a positive length (or frames)", r.seconds),
            );
        };
        if frames > self.max_frames {
            return fail(
                MOFUSION_ERROR_EXCEEDS_CONTEXT,
                format!(
                    "{frames} frames ({:.2} s) requested; this context was made for at most {} frames ({:.2} s)",
                    frames as f64 / fps,
                    self.max_frames,
                    self.max_frames as f64 / fps
                ),
            );
        }
        Ok(frames)
    }

    /// The generator's request for `r`: its condition computed into (or borrowed by) these
    /// buffers, then what it knows of the motion.
    ///
    /// # Safety
    /// The pointers of `r` are NULL or valid for the lengths it states.
    pub unsafe fn request(&mut self, r: &mofusion_request) -> Result<Request<'_>, Failure> {
        let frames = self.frames(r)?;
        let cfg = self.model.core_config();
        let (kind, dim, joints) = (cfg.conditioning.kind, cfg.conditioning.input_dim, cfg.joints());
        let wants = |k: Conditioning, what: &str| -> Result<(), Failure> {
            if kind == k {
                Ok(())
            } else {
                let why = format!("{what}: this model takes a condition of kind `{}`", kind.as_str());
                fail(MOFUSION_ERROR_INVALID_ARGUMENT, why)
            }
        };
        // each arm borrows the buffers it fills, so that the mask below can borrow its own
        let condition = match r.condition {
            MOFUSION_CONDITION_NONE => null_condition(kind, dim, &mut self.text_features)?,
            MOFUSION_CONDITION_PROMPT => {
                wants(Conditioning::Text, "prompt")?;
                match self.model.prompt(text_field(r.prompt, "prompt")?) {
                    Ok((features, tokens)) => Condition::Text { features, tokens, mask: None },
                    Err(e) => return fail(MOFUSION_ERROR_INVALID_ARGUMENT, e.to_string()),
                }
            }
            MOFUSION_CONDITION_TEXT => {
                wants(Conditioning::Text, "text")?;
                encoded_text(self.text.as_deref(), dim, text_field(r.text, "text")?, &mut self.text_features)?
            }
            MOFUSION_CONDITION_PCM => {
                wants(Conditioning::Audio, "pcm")?;
                let pcm = floats(r.pcm, r.pcm_len, "pcm")?;
                let pcm = &pcm[..pcm.len().min(pcm_input_limit(frames, cfg.fps, self.pcm_rate))];
                let music = Music {
                    rate: self.pcm_rate,
                    resampler: self.resampler.as_ref(),
                    logmel: self.logmel.as_deref_mut(),
                };
                music.log_mel(cfg.audio, pcm, &mut self.pcm, &mut self.mel)?
            }
            MOFUSION_CONDITION_FEATURES => given_features(kind, dim, r)?,
            other => {
                return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("condition {other}: not a MOFUSION_CONDITION_*"))
            }
        };
        let mut req = Request::new(frames);
        req.seed = r.seed;
        req.guidance = r.guidance;
        req.method = Method::Ddim { steps: r.steps, eta: r.eta, spacing: Spacing::Trailing };
        req.condition = condition;
        req.known = known_motion(r, frames, joints, &mut self.mask)?;
        Ok(req)
    }
}

/// The null condition of a model of `kind`: zero features for a text model (one token stands
/// for any number), none for an unconditioned one; a music model has no null request.
fn null_condition(kind: Conditioning, dim: usize, buffer: &mut Vec<f32>) -> Result<Condition<'_>, Failure> {
    match kind {
        Conditioning::None => Ok(Condition::None),
        Conditioning::Text => {
            buffer.clear();
            buffer.resize(dim, 0.0);
            Ok(Condition::Text { features: buffer, tokens: 1, mask: None })
        }
        Conditioning::Audio => {
            fail(MOFUSION_ERROR_INVALID_ARGUMENT, "this model is conditioned on music: give pcm or features")
        }
    }
}

/// `text` through the context's encoder, its features into `buffer`.
fn encoded_text<'b>(
    encoder: Option<&TextModel>,
    dim: usize,
    text: &str,
    buffer: &'b mut Vec<f32>,
) -> Result<Condition<'b>, Failure> {
    let Some(enc) = encoder else {
        return fail(
            MOFUSION_ERROR_INVALID_ARGUMENT,
            "text: this context has no text encoder (mofusion_context_params.text_encoder)",
        );
    };
    let width = enc.core_config().width;
    if width != dim {
        let why = format!("text: the encoder gives {width} features per token, the model takes {dim}");
        return fail(MOFUSION_ERROR_INVALID_ARGUMENT, why);
    }
    match enc.encode_text(&mofusion_core::Scalar, text) {
        Ok((f, tokens, _)) => {
            *buffer = f;
            Ok(Condition::Text { features: buffer, tokens, mask: None })
        }
        Err(e) => fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("text: {e}")),
    }
}

/// The context's music front end: PCM at `rate` → the model's rate → log-mel frames.
struct Music<'a> {
    rate: u32,
    resampler: Option<&'a Polyphase>,
    logmel: Option<&'a mut LogMel>,
}

impl Music<'_> {
    /// `pcm` resampled into `resampled`, its log-mel frames into `mel`.
    fn log_mel<'b>(
        self,
        audio: MelConfig,
        pcm: &[f32],
        resampled: &mut Vec<f32>,
        mel: &'b mut Vec<f32>,
    ) -> Result<Condition<'b>, Failure> {
        let n = mofusion_core::audio::resampled_len(pcm.len(), self.rate, audio.sample_rate);
        resampled.clear();
        resampled.resize(n, 0.0);
        match self.resampler {
            Some(r) => r.run(pcm, resampled),
            None => resampled.copy_from_slice(pcm),
        }
        let Some(logmel) = self.logmel else {
            return fail(MOFUSION_ERROR_STATE, "this context has no music front end");
        };
        logmel.reset();
        mel.clear();
        let mut keep = |f: &[f32]| mel.extend_from_slice(f);
        if let Err(e) = logmel.push(resampled, &mut keep) {
            return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("pcm: {e}"));
        }
        logmel.finish(&mut keep);
        Ok(Condition::Audio { mel, tokens: mel.len() / audio.n_mels })
    }
}

/// The caller's precomputed condition tokens (`features`, `feature_tokens × dim`), borrowed.
///
/// # Safety
/// `r.features` NULL or valid for that many floats.
unsafe fn given_features<'r>(kind: Conditioning, dim: usize, r: &mofusion_request) -> Result<Condition<'r>, Failure> {
    if kind == Conditioning::None {
        return fail(MOFUSION_ERROR_INVALID_ARGUMENT, "features: this model has no conditioning");
    }
    let Some(len) = r.feature_tokens.checked_mul(dim) else {
        return fail(MOFUSION_ERROR_INVALID_ARGUMENT, "feature_tokens: too many");
    };
    let f = floats(r.features, len, "features")?;
    Ok(match kind {
        Conditioning::Audio => Condition::Audio { mel: f, tokens: r.feature_tokens },
        _ => Condition::Text { features: f, tokens: r.feature_tokens, mask: None },
    })
}

/// The known positions and their mask (`[frames, joints]`, copied into `mask`), when given.
///
/// # Safety
/// `r.known_positions` and `r.known_mask` NULL or valid for `frames × joints` entries.
unsafe fn known_motion<'m>(
    r: &mofusion_request,
    frames: usize,
    joints: usize,
    mask: &'m mut Vec<bool>,
) -> Result<Option<KnownMotion<'m>>, Failure> {
    if r.known_positions.is_null() && r.known_mask.is_null() {
        return Ok(None);
    }
    if r.frames == 0 {
        // the arrays' length follows from `frames`; from seconds it would be a guess
        return fail(
            MOFUSION_ERROR_INVALID_ARGUMENT,
            "known_positions: set `frames` (the arrays are [frames, joints, 3] and [frames, joints])",
        );
    }
    let positions = floats(r.known_positions, frames * joints * 3, "known_positions")?;
    if r.known_mask.is_null() {
        return fail(MOFUSION_ERROR_NULL_POINTER, "`known_mask` is NULL (known_positions is given)");
    }
    mask.clear();
    mask.extend(std::slice::from_raw_parts(r.known_mask, frames * joints).iter().map(|&m| m != 0));
    Ok(Some(KnownMotion { positions, mask }))
}
