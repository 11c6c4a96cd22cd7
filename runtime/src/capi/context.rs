//! Contexts: everything one generation needs, allocated once for a longest request.

use super::model::{mofusion_model, mofusion_text_encoder, packs_of};
use super::mofusion_status::*;
use super::{fail, guard, non_null, non_null_mut, Failure};
use crate::engine::packs::{Packs, Prepared};
use crate::generate::StreamState;
use crate::io::resample::Polyphase;
use crate::model::text_encoder::TextModel;
use crate::{Generator, GeneratorOptions, Model, Request, Threaded};
use mofusion_core::audio::{resampled_len, LogMel};
use mofusion_core::Conditioning;
use std::sync::{Arc, OnceLock};

/// How to make a context.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_context_params {
    /// The longest request, seconds (at most 600).
    pub max_seconds: f32,
    /// Threads of this context's products, the caller's included (0: one per core).
    pub threads: u32,
    /// Reserve classifier-free guidance's second pass (ignored for unconditioned models).
    pub guidance: bool,
    /// Frames of one denoising window (0: the model's). A stream hands out
    /// `window_frames − overlap_frames` frames per chunk (the first: half the overlap more);
    /// the model's window (0) and an overlap of 90 give 1 s chunks at 30 fps that join without
    /// a seam (shorter windows make the motion faster, and their seams show).
    pub window_frames: u32,
    /// Frames consecutive windows share (0: a quarter of the window).
    pub overlap_frames: u32,
    /// The sample rate PCM requests come at, Hz (0: the model's front-end rate). Its
    /// resampling table is made here, so that requests allocate nothing.
    pub pcm_sample_rate: u32,
    /// For `MOFUSION_CONDITION_TEXT` requests (NULL: none). The context keeps it alive.
    pub text_encoder: *const mofusion_text_encoder,
}

/// The defaults: 10 s, one thread per core, guidance reserved, the model's window, PCM at the
/// model's rate, no text encoder.
#[no_mangle]
pub extern "C" fn mofusion_context_default_params() -> mofusion_context_params {
    mofusion_context_params {
        max_seconds: 10.0,
        threads: 0,
        guidance: true,
        window_frames: 0,
        overlap_frames: 0,
        pcm_sample_rate: 0,
        text_encoder: std::ptr::null(),
    }
}

/// The longest request a context can be made for, seconds.
pub const MOFUSION_MAX_SECONDS: f32 = 600.0;

/// The buffers requests are turned into, reserved at creation.
pub(crate) struct Inputs {
    pub model: Arc<Model>,
    pub text: Option<Arc<TextModel>>,
    pub max_frames: usize,
    pub pcm_rate: u32,
    pub resampler: Option<Polyphase>,
    pub logmel: Option<Box<LogMel>>,
    /// PCM resampled to the model's rate
    pub pcm: Vec<f32>,
    /// Log-mel frames `[tokens, n_mels]`
    pub mel: Vec<f32>,
    pub text_features: Vec<f32>,
    /// `[frames, joints]`
    pub mask: Vec<bool>,
}

/// The buffers a request's condition is computed into (PCM, mel, text features).
pub(crate) struct ConditionBuffers {
    pcm: Vec<f32>,
    mel: Vec<f32>,
    text_features: Vec<f32>,
}

impl Inputs {
    /// The condition buffers, taken out (and left empty here).
    pub fn take_condition_buffers(&mut self) -> ConditionBuffers {
        ConditionBuffers {
            pcm: std::mem::take(&mut self.pcm),
            mel: std::mem::take(&mut self.mel),
            text_features: std::mem::take(&mut self.text_features),
        }
    }

    /// Put back buffers taken by [`Inputs::take_condition_buffers`].
    pub fn restore_condition_buffers(&mut self, b: ConditionBuffers) {
        (self.pcm, self.mel, self.text_features) = (b.pcm, b.mel, b.text_features);
    }
}

/// A stream under way: where it is and its request (whose condition points into the
/// context's buffers, the model, or the caller's memory).
pub(crate) struct Active {
    pub state: StreamState,
    pub request: Request<'static>,
    /// `mofusion_request::rigid` of its begin
    pub rigid: bool,
}

/// Everything one generation needs (opaque); one per thread.
pub struct mofusion_context {
    // declared first, so dropped first: it borrows the backend below and the model in `inputs`
    pub(crate) generator: Generator<'static>,
    pub(crate) stream: Option<Active>,
    pub(crate) inputs: Inputs,
    /// The backend the generator runs on, its threads and the model's packs (kept alive for it).
    _prepared: Box<Prepared<'static>>,
    _threaded: Box<Threaded>,
    _packs: Arc<OnceLock<Packs>>,
}

impl mofusion_context {
    /// Bytes this context holds: the workspace and every reserved buffer.
    fn bytes(&self) -> usize {
        let i = &self.inputs;
        self.generator.memory_bytes()
            + 4 * (i.pcm.capacity() + i.mel.capacity() + i.text_features.capacity())
            + i.mask.capacity()
            + i.logmel.as_ref().map_or(0, |_| std::mem::size_of::<LogMel>())
            + i.resampler.as_ref().map_or(0, Polyphase::bytes)
    }
}

fn make(model: &mofusion_model, p: &mofusion_context_params) -> Result<Box<mofusion_context>, Failure> {
    let m = model.model.clone();
    let cfg = m.core_config();
    if !(p.max_seconds > 0.0 && p.max_seconds <= MOFUSION_MAX_SECONDS) {
        return fail(
            MOFUSION_ERROR_INVALID_ARGUMENT,
            format!("max_seconds {}: must be above 0 and at most {MOFUSION_MAX_SECONDS}", p.max_seconds),
        );
    }
    if p.threads as usize > crate::engine::pool::MAX_THREADS {
        return fail(
            MOFUSION_ERROR_INVALID_ARGUMENT,
            format!("threads {}: at most {}", p.threads, crate::engine::pool::MAX_THREADS),
        );
    }
    let max_frames = ((p.max_seconds as f64 * cfg.fps).ceil() as usize).max(1);
    let threads = if p.threads == 0 { crate::engine::threaded::default_threads() } else { p.threads as usize };
    let threaded = Box::new(Threaded::new(threads));
    let options = GeneratorOptions {
        window_frames: (p.window_frames > 0).then_some(p.window_frames as usize),
        overlap_frames: (p.overlap_frames > 0).then_some(p.overlap_frames as usize),
        max_frames: Some(max_frames),
        guidance: p.guidance,
    };
    let packs = model.packs.clone();
    // SAFETY: the generator borrows the model (kept alive by the Arc in `inputs`), the packs
    // (by the Arc in `_packs`) and the backend (boxed, so it does not move); all outlive it, as
    // `generator` is dropped first
    let (m_ref, t_ref, p_ref): (&'static Model, &'static Threaded, &'static Packs) = unsafe {
        (&*Arc::as_ptr(&m), &*(threaded.as_ref() as *const Threaded), &*(packs_of(&m, &packs) as *const Packs))
    };
    let prepared = Box::new(Prepared { threaded: t_ref, packs: p_ref });
    // SAFETY: as above: the box does not move and outlives the generator
    let b_ref: &'static Prepared<'static> = unsafe { &*(prepared.as_ref() as *const Prepared) };
    let mut generator = match Generator::new(m_ref, b_ref, options) {
        Ok(g) => g,
        Err(e) => return fail(MOFUSION_ERROR_INVALID_ARGUMENT, e.to_string()),
    };
    generator.reserve(max_frames);
    let text = if p.text_encoder.is_null() {
        None
    } else {
        // SAFETY: the caller passes NULL or a valid encoder
        Some(unsafe { &*p.text_encoder }.encoder.clone())
    };
    let mut inputs = Inputs {
        model: m.clone(),
        text,
        max_frames,
        pcm_rate: 0,
        resampler: None,
        logmel: None,
        pcm: Vec::new(),
        mel: Vec::new(),
        text_features: Vec::new(),
        mask: vec![false; max_frames * cfg.joints()],
    };
    if cfg.conditioning.kind == Conditioning::Audio {
        audio_inputs(&mut inputs, cfg, p.pcm_sample_rate, max_frames)?;
    }
    Ok(Box::new(mofusion_context {
        generator,
        stream: None,
        inputs,
        _prepared: prepared,
        _threaded: threaded,
        _packs: packs,
    }))
}

/// The PCM requests' resampling table, front end and buffers, for `max_frames` of motion.
fn audio_inputs(
    inputs: &mut Inputs,
    cfg: &mofusion_core::Config,
    pcm_sample_rate: u32,
    max_frames: usize,
) -> Result<(), Failure> {
    let a = cfg.audio;
    let rate = if pcm_sample_rate == 0 { a.sample_rate } else { pcm_sample_rate };
    if rate > 1_000_000 {
        return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("pcm_sample_rate {rate}: at most 1 MHz"));
    }
    if rate != a.sample_rate {
        match Polyphase::new(rate, a.sample_rate) {
            Some(r) => inputs.resampler = Some(r),
            None => {
                return fail(
                    MOFUSION_ERROR_INVALID_ARGUMENT,
                    format!("pcm_sample_rate {rate}: no resampling table to {} Hz fits", a.sample_rate),
                )
            }
        }
    }
    inputs.pcm_rate = rate;
    let samples = resampled_len(pcm_input_limit(max_frames, cfg.fps, rate), rate, a.sample_rate);
    inputs.pcm = Vec::with_capacity(samples);
    inputs.mel = Vec::with_capacity(a.frames(samples) * a.n_mels);
    match LogMel::new(a) {
        Ok(l) => inputs.logmel = Some(Box::new(l)),
        Err(e) => return fail(MOFUSION_ERROR_MODEL, e.to_string()),
    }
    Ok(())
}

/// The PCM samples (at `rate`) a request of `frames` frames uses: its duration and half a
/// second more (the front end's window reaches past the last frame); the rest is ignored.
pub(crate) fn pcm_input_limit(frames: usize, fps: f64, rate: u32) -> usize {
    ((frames as f64 / fps + 0.5) * rate as f64).ceil() as usize
}

/// Make a context for `model` into `*out`; `params` may be NULL (the defaults). Everything a
/// request up to `max_seconds` needs is allocated here.
///
/// # Safety
/// `model` NULL or valid; `params` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_context_new(
    model: *const mofusion_model,
    params: *const mofusion_context_params,
    out: *mut *mut mofusion_context,
) -> super::mofusion_status {
    guard(|| {
        let out = non_null_mut(out, "out")?;
        *out = std::ptr::null_mut();
        let model = non_null(model, "model")?;
        let params = params.as_ref().copied().unwrap_or_else(|| mofusion_context_default_params());
        *out = Box::into_raw(make(model, &params)?);
        Ok(())
    })
}

/// Free a context (NULL is fine).
///
/// # Safety
/// `ctx` is NULL or came from `mofusion_context_new` and is not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn mofusion_context_free(ctx: *mut mofusion_context) {
    if !ctx.is_null() {
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(Box::from_raw(ctx))));
    }
}

/// Bytes the context holds (workspace, motion buffers, front-end buffers), or 0 for NULL.
///
/// # Safety
/// `ctx` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn mofusion_context_memory_bytes(ctx: *const mofusion_context) -> usize {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ctx.as_ref().map_or(0, |c| c.bytes()))).unwrap_or(0)
}

/// The most frames one stream chunk holds (size a chunk buffer as this × joints × 3
/// floats), or 0 for NULL.
///
/// # Safety
/// `ctx` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn mofusion_context_max_chunk_frames(ctx: *const mofusion_context) -> usize {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        ctx.as_ref().map_or(0, |c| c.generator.max_chunk_frames())
    }))
    .unwrap_or(0)
}
