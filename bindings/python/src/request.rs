//! A request from Python's keyword arguments, owned (so that generation can run with the GIL
//! released, or on a stream's thread) and checked as the `mofusion generate` command checks it.

use crate::errors::{error, Kind, OrRaise};
use crate::text::TextEncoder;
use mofusion::io::audio;
use mofusion::{Condition, KnownMotion, Model, Request};
use mofusion_core::{Conditioning, Method, Spacing};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// The condition of a request, with the values it borrows owned.
#[derive(Clone, Debug)]
pub enum Cond {
    None,
    /// A prompt of the model's bank, looked up when the request is made.
    Prompt(String),
    /// Text-encoder features `[tokens, input_dim]` (the null condition is one zero token).
    Text(Vec<f32>, usize),
    /// Log-mel frames `[tokens, n_mels]`.
    Audio(Vec<f32>, usize),
}

/// One request, owned.
#[derive(Clone, Debug)]
pub struct Job {
    pub frames: usize,
    pub seed: u64,
    pub method: Method,
    pub guidance: f32,
    pub condition: Cond,
    /// Known positions `[frames, joints, 3]` and their mask `[frames, joints]`.
    pub known: Option<(Vec<f32>, Vec<bool>)>,
    pub foot_lock: bool,
    pub rigid: bool,
}

impl Job {
    /// The generator's request over this job's values (`model` holds the prompt bank).
    pub fn request<'a>(&'a self, model: &'a Model) -> Result<Request<'a>, mofusion::model::PromptError> {
        let mut r = Request::new(self.frames);
        r.seed = self.seed;
        r.method = self.method;
        r.guidance = self.guidance;
        r.condition = match &self.condition {
            Cond::None => Condition::None,
            Cond::Prompt(name) => {
                let (features, tokens) = model.prompt(name)?;
                Condition::Text { features, tokens, mask: None }
            }
            Cond::Text(features, tokens) => Condition::Text { features, tokens: *tokens, mask: None },
            Cond::Audio(mel, tokens) => Condition::Audio { mel, tokens: *tokens },
        };
        r.known = self.known.as_ref().map(|(positions, mask)| KnownMotion { positions, mask });
        Ok(r)
    }
}

/// The keyword arguments of `Model.generate` and `Model.stream`.
pub struct Args<'py> {
    pub prompt: Option<String>,
    pub text: Option<String>,
    pub text_encoder: Option<PyRef<'py, TextEncoder>>,
    pub condition: Option<Bound<'py, PyAny>>,
    pub music: Option<Bound<'py, PyAny>>,
    pub sample_rate: Option<u32>,
    pub seconds: Option<f64>,
    pub frames: Option<usize>,
    pub steps: Option<u32>,
    pub eta: Option<f32>,
    pub spacing: String,
    pub ddpm: bool,
    pub seed: u64,
    pub guidance: Option<f32>,
    pub known: Option<Bound<'py, PyAny>>,
    pub mask: Option<Bound<'py, PyAny>>,
    pub foot_lock: bool,
    pub rigid: bool,
}

/// `x` as a C-contiguous float32 array: its shape and values.
pub fn floats(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f32>)> {
    let np = py.import("numpy")?;
    let a = np
        .call_method1("ascontiguousarray", (x, "float32"))
        .map_err(|e| error(Kind::Request, format!("{what}: not an array of numbers ({e})")))?;
    let a = a.cast_into::<numpy::PyArrayDyn<f32>>().map_err(|e| error(Kind::Request, format!("{what}: {e}")))?;
    let values = a.readonly().as_slice().map(|s| s.to_vec()).map_err(|e| error(Kind::Request, e.to_string()))?;
    Ok((a.shape().to_vec(), values))
}

/// `x` as booleans: its shape and values.
fn bools(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<bool>)> {
    let np = py.import("numpy")?;
    let a = np
        .call_method1("ascontiguousarray", (x, "bool"))
        .map_err(|e| error(Kind::Request, format!("{what}: not an array of booleans ({e})")))?;
    let a = a.cast_into::<numpy::PyArrayDyn<bool>>().map_err(|e| error(Kind::Request, format!("{what}: {e}")))?;
    let values = a.readonly().as_slice().map(|s| s.to_vec()).map_err(|e| error(Kind::Request, e.to_string()))?;
    Ok((a.shape().to_vec(), values))
}

/// The log-mel frames of `music`: a file path, or mono samples with `sample_rate`; and the
/// music's length in seconds.
fn music_mel(
    py: Python<'_>,
    model: &Model,
    music: &Bound<'_, PyAny>,
    rate: Option<u32>,
) -> PyResult<(Vec<f32>, usize, f64)> {
    let clip = if let Ok(path) = music.extract::<std::path::PathBuf>() {
        audio::decode_file(&path).map_err(|e| error(Kind::Input, format!("music {}: {e}", path.display())))?
    } else {
        let rate = rate.ok_or_else(|| error(Kind::Request, "music as samples needs sample_rate (Hz)"))?;
        let (shape, samples) = floats(py, "music", music)?;
        if shape.len() != 1 {
            return Err(error(Kind::Request, format!("music: shape {shape:?}, expected mono samples [n]")));
        }
        if let Some(i) = samples.iter().position(|v| !v.is_finite()) {
            return Err(error(Kind::Input, format!("music: NaN or infinite sample at {i}")));
        }
        audio::Audio { sample_rate: rate, channels: 1, samples }
    };
    let seconds = clip.samples.len() as f64 / clip.sample_rate.max(1) as f64;
    let (mel, tokens) = audio::log_mel(&clip, model.core_config().audio).or_raise(Kind::Input)?;
    Ok((mel, tokens, seconds))
}

/// The job of `a` on `model`, every argument checked.
pub fn job(py: Python<'_>, model: &Model, a: Args<'_>) -> PyResult<Job> {
    let cfg = model.core_config();
    let kind = cfg.conditioning.kind;
    let given = [a.prompt.is_some(), a.text.is_some(), a.condition.is_some(), a.music.is_some()];
    if given.iter().filter(|&&g| g).count() > 1 {
        return Err(error(Kind::Request, "give one of prompt, text, condition, music"));
    }
    let music = match &a.music {
        Some(_) if kind != Conditioning::Audio => {
            return Err(error(Kind::Request, "music: this model is not conditioned on audio"))
        }
        Some(m) => Some(music_mel(py, model, m, a.sample_rate)?),
        None => None,
    };
    let frames = match (a.frames, a.seconds, &music) {
        (Some(_), Some(_), _) => return Err(error(Kind::Request, "give seconds or frames, not both")),
        (Some(f), _, _) => f,
        (None, Some(s), _) if s.is_finite() && s > 0.0 => Request::frames_for(s, cfg.fps),
        (None, Some(s), _) => return Err(error(Kind::Request, format!("seconds={s}: must be a positive number"))),
        (None, None, Some((_, _, seconds))) => ((seconds * cfg.fps).floor() as usize).max(1),
        (None, None, None) => return Err(error(Kind::Request, "give the length with seconds= or frames=")),
    };
    let advice = model.config.sampler();
    let spacing = Spacing::parse(&a.spacing).ok_or_else(|| {
        let names: Vec<&str> = Spacing::ALL.iter().map(|s| s.as_str()).collect();
        error(Kind::Request, format!("spacing={:?}: not one of {}", a.spacing, names.join(", ")))
    })?;
    let (steps, eta) = (a.steps.unwrap_or(advice.steps), a.eta.unwrap_or(advice.eta));
    let method = if a.ddpm { Method::Ddpm } else { Method::Ddim { steps, eta, spacing } };
    let mut guidance = a.guidance.unwrap_or(advice.guidance);
    let condition = if let Some((mel, tokens, _)) = music {
        Cond::Audio(mel, tokens)
    } else if let Some(name) = a.prompt {
        model.prompt(&name).or_raise(Kind::Prompt)?;
        Cond::Prompt(name)
    } else if let Some(text) = a.text {
        let enc = a.text_encoder.ok_or_else(|| error(Kind::Request, "text= needs text_encoder= (a TextEncoder)"))?;
        let (features, tokens) = enc.encode(py, &text)?;
        Cond::Text(features, tokens)
    } else if let Some(c) = &a.condition {
        let (shape, values) = floats(py, "condition", c)?;
        if shape.len() != 2 {
            return Err(error(Kind::Request, format!("condition: shape {shape:?}, expected [tokens, features]")));
        }
        match kind {
            Conditioning::Audio => Cond::Audio(values, shape[0]),
            Conditioning::Text => Cond::Text(values, shape[0]),
            Conditioning::None => return Err(error(Kind::Request, "condition: this model has no conditioning")),
        }
    } else if kind == Conditioning::Text {
        // no prompt: the null condition condition-dropout trained (one zero token), unguided
        if a.guidance.is_some_and(|g| g != 1.0) {
            return Err(error(Kind::Request, "guidance needs a condition (prompt, text or condition)"));
        }
        guidance = 1.0;
        Cond::Text(vec![0.0; cfg.conditioning.input_dim], 1)
    } else {
        Cond::None
    };
    let joints = cfg.joints();
    let known = match (&a.known, &a.mask) {
        (None, None) => None,
        (Some(k), Some(m)) => {
            let (shape, positions) = floats(py, "known", k)?;
            if shape != [frames, joints, 3] {
                return Err(error(Kind::Request, format!("known: shape {shape:?}, expected [{frames}, {joints}, 3]")));
            }
            let (mshape, mask) = bools(py, "mask", m)?;
            if mshape != [frames, joints] {
                return Err(error(Kind::Request, format!("mask: shape {mshape:?}, expected [{frames}, {joints}]")));
            }
            Some((positions, mask))
        }
        _ => return Err(error(Kind::Request, "known= and mask= go together")),
    };
    Ok(Job { frames, seed: a.seed, method, guidance, condition, known, foot_lock: a.foot_lock, rigid: a.rigid })
}
