//! Generating: a whole motion into the caller's buffer, or a stream of chunks.

use super::context::{mofusion_context, Active};
use super::mofusion_status::{self, *};
use super::request::mofusion_request;
use super::{fail, guard, non_null, non_null_mut, Failure};
use crate::generate::GenerateError;
use crate::Request;

/// The status and message of a generator error.
fn failure(e: GenerateError) -> Failure {
    let status: mofusion_status = match &e {
        GenerateError::Request { field: "out", .. } => MOFUSION_ERROR_BUFFER_TOO_SMALL,
        GenerateError::Request { .. } => MOFUSION_ERROR_INVALID_ARGUMENT,
        GenerateError::Core(mofusion_core::Error::Request { .. })
        | GenerateError::Core(mofusion_core::Error::NonFinite { .. })
        | GenerateError::Core(mofusion_core::Error::Context { .. }) => MOFUSION_ERROR_INVALID_ARGUMENT,
        GenerateError::Core(mofusion_core::Error::ExceedsPlan { .. }) => MOFUSION_ERROR_EXCEEDS_CONTEXT,
        GenerateError::Core(_) => MOFUSION_ERROR_RUN,
    };
    Failure(status, e.to_string())
}

/// `out_len` floats at `out`, checked against the `need` of a motion of `frames` frames
/// of `joints` joints.
unsafe fn out_buffer<'a>(
    out: *mut f32,
    out_len: usize,
    frames: usize,
    joints: usize,
) -> Result<&'a mut [f32], Failure> {
    let need = frames * joints * 3;
    if out.is_null() {
        return fail(MOFUSION_ERROR_NULL_POINTER, "`out` is NULL");
    }
    if out_len < need {
        return fail(
            MOFUSION_ERROR_BUFFER_TOO_SMALL,
            format!("`out` holds {out_len} floats; {frames} frames × {joints} joints × 3 needs {need}"),
        );
    }
    Ok(std::slice::from_raw_parts_mut(out, out_len))
}

/// Generate the motion `request` asks for into `out` (`out_len` floats; the motion is
/// `[frames, joints, 3]`, metres, y up) and its frame count into `*frames_out` (may be NULL).
/// Allocates nothing (except for `MOFUSION_CONDITION_TEXT`, whose tokenizer does). Ends a
/// stream under way on this context.
///
/// # Safety
/// `ctx` NULL or valid and not used by another thread during the call; `request` NULL or
/// valid, its pointers valid for the lengths it states; `out` NULL or `out_len` writable
/// floats; `frames_out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_generate(
    ctx: *mut mofusion_context,
    request: *const mofusion_request,
    out: *mut f32,
    out_len: usize,
    frames_out: *mut usize,
) -> mofusion_status {
    guard(|| {
        let ctx = non_null_mut(ctx, "ctx")?;
        let r = non_null(request, "request")?;
        ctx.stream = None;
        let frames = ctx.inputs.frames(r)?;
        let joints = ctx.inputs.model.core_config().joints();
        let need = frames * joints * 3;
        let out = out_buffer(out, out_len, frames, joints)?;
        let req = ctx.inputs.request(r)?;
        ctx.generator.generate_into(&req, &mut out[..need], &mut |_| {}).map_err(failure)?;
        if let Some(f) = frames_out.as_mut() {
            *f = frames;
        }
        Ok(())
    })
}

/// One chunk of a stream (`mofusion_stream_next`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct mofusion_chunk {
    /// The chunk's first frame in the whole motion.
    pub start: usize,
    /// Frames written to `out` (0: the stream has ended, nothing written).
    pub frames: usize,
    /// Whether this was the motion's last chunk.
    pub last: bool,
}

/// Begin generating `request` chunk by chunk on `ctx` (ending any stream under way). Each
/// `mofusion_stream_next` then runs one window and hands out the frames that became final,
/// continuing the previous chunk through the overlap mask: together the chunks are, bit for
/// bit, the motion `mofusion_generate` gives. The request's `features` (if any) must stay
/// valid until the stream ends; everything else is copied.
///
/// # Safety
/// As for `mofusion_generate`.
#[no_mangle]
pub unsafe extern "C" fn mofusion_stream_begin(
    ctx: *mut mofusion_context,
    request: *const mofusion_request,
) -> mofusion_status {
    guard(|| {
        let ctx = non_null_mut(ctx, "ctx")?;
        let r = non_null(request, "request")?;
        ctx.stream = None;
        let mut req = ctx.inputs.request(r)?;
        let state = ctx.generator.begin(&req).map_err(failure)?;
        // the known parts are copied by `begin`; the condition lives in the context's buffers,
        // the model, or (features) the caller's memory, all of which outlive the stream
        req.known = None;
        let request: Request<'static> = std::mem::transmute::<Request<'_>, Request<'static>>(req);
        ctx.stream = Some(Active { state, request });
        Ok(())
    })
}

/// Run the stream's next window and write its final frames into `out` (`out_len` floats;
/// `mofusion_context_max_chunk_frames(ctx)` × joints × 3 always suffice) and what was written
/// into `*chunk`. After the last chunk, returns `MOFUSION_OK` with `chunk->frames` 0.
/// Allocates nothing.
///
/// # Safety
/// `ctx` NULL or valid and not used by another thread during the call; `out` NULL or
/// `out_len` writable floats; `chunk` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_stream_next(
    ctx: *mut mofusion_context,
    out: *mut f32,
    out_len: usize,
    chunk: *mut mofusion_chunk,
) -> mofusion_status {
    guard(|| {
        let ctx = non_null_mut(ctx, "ctx")?;
        let chunk = non_null_mut(chunk, "chunk")?;
        *chunk = mofusion_chunk::default();
        let Some(active) = ctx.stream.as_mut() else {
            return fail(MOFUSION_ERROR_STATE, "no stream under way on this context (mofusion_stream_begin)");
        };
        if out.is_null() {
            return fail(MOFUSION_ERROR_NULL_POINTER, "`out` is NULL");
        }
        let out = std::slice::from_raw_parts_mut(out, out_len);
        match ctx.generator.next_chunk(&mut active.state, &active.request, out, &mut |_| {}) {
            Ok(Some(range)) => {
                *chunk = mofusion_chunk {
                    start: range.start,
                    frames: range.len(),
                    last: range.end == active.request.frames,
                };
                Ok(())
            }
            Ok(None) => {
                ctx.stream = None;
                Ok(())
            }
            Err(e) => {
                ctx.stream = None;
                Err(failure(e))
            }
        }
    })
}
