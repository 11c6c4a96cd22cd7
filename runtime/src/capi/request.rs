//! A C request turned into the generator's [`Request`], its condition in the context's
//! buffers (log-mel of PCM, text features) or borrowed (a prompt of the bank, the caller's
//! features).

use super::context::{pcm_input_limit, Inputs};
use super::mofusion_status::*;
use super::{fail, Failure};
use crate::{Condition, KnownMotion, Request};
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
}

/// Seed 0, 5 s, DDIM-20 with η 0, no guidance, no condition, nothing known.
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
    /// buffers.
    ///
    /// # Safety
    /// The pointers of `r` are NULL or valid for the lengths it states.
    pub unsafe fn request(&mut self, r: &mofusion_request) -> Result<Request<'_>, Failure> {
        let frames = self.frames(r)?;
        let model = &*self.model;
        let cfg = model.core_config();
        let mut req = Request::new(frames);
        req.seed = r.seed;
        req.guidance = r.guidance;
        req.method = Method::Ddim { steps: r.steps, eta: r.eta, spacing: Spacing::Trailing };
        let kind = cfg.conditioning.kind;
        let wants = |k: Conditioning, what: &str| -> Result<(), Failure> {
            if kind == k {
                Ok(())
            } else {
                fail(
                    MOFUSION_ERROR_INVALID_ARGUMENT,
                    format!("{what}: this model takes a condition of kind `{}`", kind.as_str()),
                )
            }
        };
        req.condition = match r.condition {
            MOFUSION_CONDITION_NONE => match kind {
                Conditioning::None => Condition::None,
                // the null condition: zero features (one token stands for any number)
                Conditioning::Text => {
                    self.text_features.clear();
                    self.text_features.resize(cfg.conditioning.input_dim, 0.0);
                    Condition::Text { features: &self.text_features, tokens: 1, mask: None }
                }
                Conditioning::Audio => {
                    return fail(
                        MOFUSION_ERROR_INVALID_ARGUMENT,
                        "this model is conditioned on music: give pcm or features",
                    )
                }
            },
            MOFUSION_CONDITION_PROMPT => {
                wants(Conditioning::Text, "prompt")?;
                let name = text_field(r.prompt, "prompt")?;
                match model.prompt(name) {
                    Ok((features, tokens)) => Condition::Text { features, tokens, mask: None },
                    Err(e) => return fail(MOFUSION_ERROR_INVALID_ARGUMENT, e.to_string()),
                }
            }
            MOFUSION_CONDITION_TEXT => {
                wants(Conditioning::Text, "text")?;
                let text = text_field(r.text, "text")?;
                let Some(enc) = &self.text else {
                    return fail(
                        MOFUSION_ERROR_INVALID_ARGUMENT,
                        "text: this context has no text encoder (mofusion_context_params.text_encoder)",
                    );
                };
                if enc.core_config().width != cfg.conditioning.input_dim {
                    return fail(
                        MOFUSION_ERROR_INVALID_ARGUMENT,
                        format!(
                            "text: the encoder gives {} features per token, the model takes {}",
                            enc.core_config().width,
                            cfg.conditioning.input_dim
                        ),
                    );
                }
                let cx = mofusion_core::Scalar;
                match enc.encode_text(&cx, text) {
                    Ok((f, tokens, _)) => {
                        self.text_features = f;
                        Condition::Text { features: &self.text_features, tokens, mask: None }
                    }
                    Err(e) => return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("text: {e}")),
                }
            }
            MOFUSION_CONDITION_PCM => {
                wants(Conditioning::Audio, "pcm")?;
                let pcm = floats(r.pcm, r.pcm_len, "pcm")?;
                let pcm = &pcm[..pcm.len().min(pcm_input_limit(frames, cfg.fps, self.pcm_rate))];
                let a = cfg.audio;
                let n = mofusion_core::audio::resampled_len(pcm.len(), self.pcm_rate, a.sample_rate);
                self.pcm.clear();
                self.pcm.resize(n, 0.0);
                match &self.resampler {
                    Some(r) => r.run(pcm, &mut self.pcm),
                    None => self.pcm.copy_from_slice(pcm),
                }
                let Some(logmel) = self.logmel.as_mut() else {
                    return fail(MOFUSION_ERROR_STATE, "this context has no music front end");
                };
                logmel.reset();
                self.mel.clear();
                let mel = &mut self.mel;
                let mut keep = |f: &[f32]| mel.extend_from_slice(f);
                if let Err(e) = logmel.push(&self.pcm, &mut keep) {
                    return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("pcm: {e}"));
                }
                logmel.finish(&mut keep);
                Condition::Audio { mel: &self.mel, tokens: self.mel.len() / a.n_mels }
            }
            MOFUSION_CONDITION_FEATURES => {
                let dim = cfg.conditioning.input_dim;
                if kind == Conditioning::None {
                    return fail(MOFUSION_ERROR_INVALID_ARGUMENT, "features: this model has no conditioning");
                }
                let Some(len) = r.feature_tokens.checked_mul(dim) else {
                    return fail(MOFUSION_ERROR_INVALID_ARGUMENT, "feature_tokens: too many");
                };
                let f = floats(r.features, len, "features")?;
                match kind {
                    Conditioning::Audio => Condition::Audio { mel: f, tokens: r.feature_tokens },
                    _ => Condition::Text { features: f, tokens: r.feature_tokens, mask: None },
                }
            }
            other => {
                return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("condition {other}: not a MOFUSION_CONDITION_*"))
            }
        };
        if !r.known_positions.is_null() || !r.known_mask.is_null() {
            if r.frames == 0 {
                // the arrays' length follows from `frames`; from seconds it would be a guess
                return fail(
                    MOFUSION_ERROR_INVALID_ARGUMENT,
                    "known_positions: set `frames` (the arrays are [frames, joints, 3] and [frames, joints])",
                );
            }
            let joints = cfg.joints();
            let positions = floats(r.known_positions, frames * joints * 3, "known_positions")?;
            if r.known_mask.is_null() {
                return fail(MOFUSION_ERROR_NULL_POINTER, "`known_mask` is NULL (known_positions is given)");
            }
            let mask = std::slice::from_raw_parts(r.known_mask, frames * joints);
            self.mask.clear();
            self.mask.extend(mask.iter().map(|&m| m != 0));
            req.known = Some(KnownMotion { positions, mask: &self.mask });
        }
        Ok(req)
    }
}
