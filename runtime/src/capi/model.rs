//! Models (and text encoders) from a file or from memory.

use super::mofusion_status::{self, *};
use super::{fail, guard, non_null, non_null_mut, Failure};
use crate::engine::packs::Packs;
use crate::error::LoadError;
use crate::model::text_encoder::TextModel;
use crate::Model;
use mofusion_core::Conditioning;
use std::ffi::{c_char, CStr, CString};
use std::sync::{Arc, OnceLock};

/// A loaded, validated model file (opaque). Read only: share it between threads freely.
pub struct mofusion_model {
    pub(crate) model: Arc<Model>,
    /// The model's weights packed for this CPU's kernels, at load or at the first context,
    /// shared by every context.
    pub(crate) packs: Arc<OnceLock<Packs>>,
    prompts: Vec<CString>,
    joint_names: Vec<CString>,
}

/// One joint of a model's skeleton (`mofusion_model_joint`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_joint {
    /// The joint's name (NUL-terminated UTF-8), owned by the model: valid until
    /// `mofusion_model_free`.
    pub name: *const c_char,
    /// Its parent's index, −1 for the root (joint 0); every parent comes before its child.
    pub parent: i32,
    /// Its left/right counterpart's index (itself for a joint on the body's centre line).
    pub mirror: u32,
    /// The rest pose: its offset from its parent, metres, y up, facing +z, with every rotation
    /// zero (the root's: its rest position). All zero when the file has no rest pose.
    pub rest_offset: [f64; 3],
    /// Whether the model predicts this joint's floor contact (a contact channel).
    pub contact: bool,
}

/// How to load a model.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_model_params {
    /// Pack the weights for this CPU's kernels at load (true), or at the first context.
    pub pack_at_load: bool,
    /// `mofusion_model_load_from_memory`: copy the tensors (true), or read them in place
    /// (false, the default: nothing copied when the image and its tensors are aligned).
    pub copy_memory: bool,
}

/// The defaults: pack at load, read a memory image in place.
#[no_mangle]
pub extern "C" fn mofusion_model_default_params() -> mofusion_model_params {
    mofusion_model_params { pack_at_load: true, copy_memory: false }
}

/// The conditioning a model takes (`mofusion_model_info::conditioning`).
pub type mofusion_conditioning = u32;
/// An unconditioned model.
pub const MOFUSION_CONDITIONING_NONE: mofusion_conditioning = 0;
/// Music: PCM samples or log-mel features.
pub const MOFUSION_CONDITIONING_AUDIO: mofusion_conditioning = 1;
/// Text: a prompt of the bank, text (with a text encoder) or token features.
pub const MOFUSION_CONDITIONING_TEXT: mofusion_conditioning = 2;

/// What a model is.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_model_info {
    /// Joints of the skeleton; a motion is `[frames, joints, 3]` floats, metres, y up.
    pub joints: u32,
    /// Frames per second of the motion.
    pub fps: f64,
    /// `MOFUSION_CONDITIONING_*`.
    pub conditioning: mofusion_conditioning,
    /// Floats per token of the conditioning features (mel bands, text-encoder width).
    pub feature_dim: u32,
    /// Sample rate the music front end works at (audio models), Hz; 0 otherwise.
    pub sample_rate: u32,
    /// Frames of one denoising window.
    pub window_frames: u32,
    /// Entries of the prompt bank (`mofusion_model_prompt`).
    pub prompts: u32,
    /// Parameters of the denoiser.
    pub parameters: u64,
    /// Bytes of the model file.
    pub file_bytes: u64,
    /// Whether the weights are read in place from the caller's memory (not copied).
    pub weights_in_place: bool,
}

/// A `path` argument: a NUL-terminated UTF-8 string.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string.
unsafe fn path_arg<'a>(path: *const c_char) -> Result<&'a str, Failure> {
    let path = non_null(path, "path")?;
    match CStr::from_ptr(path).to_str() {
        Ok(p) => Ok(p),
        Err(_) => fail(MOFUSION_ERROR_INVALID_ARGUMENT, "`path` is not UTF-8"),
    }
}

fn load_status(e: &LoadError) -> mofusion_status {
    match e {
        LoadError::Io { .. } => MOFUSION_ERROR_IO,
        _ => MOFUSION_ERROR_MODEL,
    }
}

/// `model`'s packs in `packs`, made at the first call.
pub(crate) fn packs_of<'p>(model: &Model, packs: &'p OnceLock<Packs>) -> &'p Packs {
    packs.get_or_init(|| crate::generate::packs_for(model, crate::engine::gemm::Isa::detect()))
}

fn finish_load(
    loaded: Result<Model, LoadError>,
    what: &str,
    params: *const mofusion_model_params,
    out: &mut *mut mofusion_model,
) -> Result<(), Failure> {
    // SAFETY: the caller passes NULL or a valid params struct
    let params = unsafe { params.as_ref() }.copied().unwrap_or_else(|| mofusion_model_default_params());
    let model = match loaded {
        Ok(m) => m,
        Err(e) => return fail(load_status(&e), format!("{what}: {e}")),
    };
    let packs = Arc::new(OnceLock::new());
    if params.pack_at_load {
        packs_of(&model, &packs);
    }
    let prompts = model.config.file.prompts.iter().map(|p| CString::new(p.as_str()).unwrap_or_default()).collect();
    let joint_names =
        model.config.file.skeleton.names.iter().map(|n| CString::new(n.as_str()).unwrap_or_default()).collect();
    *out = Box::into_raw(Box::new(mofusion_model { model: Arc::new(model), packs, prompts, joint_names }));
    Ok(())
}

/// Load the model file at `path` (UTF-8) into `*out`. `params` may be NULL (the defaults).
/// On failure `*out` is left NULL and `mofusion_last_error()` says why.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string; `params` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_load(
    path: *const c_char,
    params: *const mofusion_model_params,
    out: *mut *mut mofusion_model,
) -> mofusion_status {
    guard(|| {
        let out = non_null_mut(out, "out")?;
        *out = std::ptr::null_mut();
        let path = path_arg(path)?;
        finish_load(Model::load(path), path, params, out)
    })
}

/// Load a model from the `len` bytes at `data` (a model image in memory, flash or a
/// memory-mapped file) into `*out`. By default the weights are read in place, not copied
/// (when `data` is 8-byte aligned and its tensors aligned, as `mofusion-export convert` writes
/// them; otherwise, or with `params->copy_memory`, they are copied): then `data` must stay
/// valid and unchanged until the model and every context made from it are freed. `params`
/// may be NULL.
///
/// # Safety
/// `data` is NULL or points to `len` readable bytes that outlive the model and its contexts
/// (unless copied); `params` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_load_from_memory(
    data: *const u8,
    len: usize,
    params: *const mofusion_model_params,
    out: *mut *mut mofusion_model,
) -> mofusion_status {
    guard(|| {
        let out = non_null_mut(out, "out")?;
        *out = std::ptr::null_mut();
        non_null(data, "data")?;
        let copy = params.as_ref().is_some_and(|p| p.copy_memory);
        let loaded = if copy {
            Model::from_bytes(std::slice::from_raw_parts(data, len))
        } else {
            // SAFETY: the caller keeps the image valid and unchanged for the model's life
            // (the function's contract)
            Model::from_static(std::slice::from_raw_parts(data, len))
        };
        finish_load(loaded, "model image", params, out)
    })
}

/// Free a model (NULL is fine). Contexts made from it keep it alive until they are freed.
///
/// # Safety
/// `model` is NULL or came from `mofusion_model_load*` and is not used after this call.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_free(model: *mut mofusion_model) {
    if !model.is_null() {
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(Box::from_raw(model))));
    }
}

/// Fill `*out` with what `model` is.
///
/// # Safety
/// `model` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_get_info(
    model: *const mofusion_model,
    out: *mut mofusion_model_info,
) -> mofusion_status {
    guard(|| {
        let m = &non_null(model, "model")?.model;
        let out = non_null_mut(out, "out")?;
        let cfg = m.core_config();
        let conditioning = match cfg.conditioning.kind {
            Conditioning::None => MOFUSION_CONDITIONING_NONE,
            Conditioning::Audio => MOFUSION_CONDITIONING_AUDIO,
            Conditioning::Text => MOFUSION_CONDITIONING_TEXT,
        };
        *out = mofusion_model_info {
            joints: cfg.joints() as u32,
            fps: cfg.fps,
            conditioning,
            feature_dim: cfg.conditioning.input_dim as u32,
            sample_rate: if conditioning == MOFUSION_CONDITIONING_AUDIO { cfg.audio.sample_rate } else { 0 },
            window_frames: m.config.file.window_frames as u32,
            prompts: m.config.file.prompts.len() as u32,
            parameters: m.parameters() as u64,
            file_bytes: m.file_bytes() as u64,
            weights_in_place: m.in_place(),
        };
        Ok(())
    })
}

/// Joint `index` of `model`'s skeleton into `*out`: name, parent, mirror, rest offset and
/// whether its contact is predicted (`index` below `mofusion_model_info.joints`).
///
/// # Safety
/// `model` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_joint(
    model: *const mofusion_model,
    index: usize,
    out: *mut mofusion_joint,
) -> mofusion_status {
    guard(|| {
        let m = non_null(model, "model")?;
        let out = non_null_mut(out, "out")?;
        let sk = &m.model.config.file.skeleton;
        let Some(name) = m.joint_names.get(index) else {
            return fail(
                MOFUSION_ERROR_INVALID_ARGUMENT,
                format!("joint {index}: the skeleton has {} joints", m.joint_names.len()),
            );
        };
        *out = mofusion_joint {
            name: name.as_ptr(),
            parent: sk.parents[index] as i32,
            mirror: sk.mirror[index] as u32,
            rest_offset: sk.offsets.get(index).copied().unwrap_or([0.0; 3]),
            contact: m.model.core_config().contacts().contains(&index),
        };
        Ok(())
    })
}

/// The name of prompt-bank entry `index` into `*out`: a string owned by `model`, valid until
/// `mofusion_model_free(model)`.
///
/// # Safety
/// `model` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_model_prompt(
    model: *const mofusion_model,
    index: usize,
    out: *mut *const c_char,
) -> mofusion_status {
    guard(|| {
        let m = non_null(model, "model")?;
        let out = non_null_mut(out, "out")?;
        match m.prompts.get(index) {
            Some(p) => {
                *out = p.as_ptr();
                Ok(())
            }
            None => fail(
                MOFUSION_ERROR_INVALID_ARGUMENT,
                format!("prompt {index}: the bank holds {} prompts", m.prompts.len()),
            ),
        }
    })
}

/// A text encoder (opaque), for requests with `MOFUSION_CONDITION_TEXT`. Read only.
pub struct mofusion_text_encoder {
    pub(crate) encoder: Arc<TextModel>,
}

/// Load a text-encoder file (`mofusion-export text-encoder`) into `*out`.
///
/// # Safety
/// `path` NULL or a NUL-terminated string; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_text_encoder_load(
    path: *const c_char,
    out: *mut *mut mofusion_text_encoder,
) -> mofusion_status {
    guard(|| {
        let out = non_null_mut(out, "out")?;
        *out = std::ptr::null_mut();
        let path = path_arg(path)?;
        match TextModel::load(path) {
            Ok(e) => {
                *out = Box::into_raw(Box::new(mofusion_text_encoder { encoder: Arc::new(e) }));
                Ok(())
            }
            Err(e) => fail(load_status(&e), format!("{path}: {e}")),
        }
    })
}

/// Free a text encoder (NULL is fine); contexts using it keep it alive.
///
/// # Safety
/// `encoder` is NULL or came from `mofusion_text_encoder_load` and is not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn mofusion_text_encoder_free(encoder: *mut mofusion_text_encoder) {
    if !encoder.is_null() {
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(Box::from_raw(encoder))));
    }
}
