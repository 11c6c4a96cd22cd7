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
        ctx.inputs.check_rigid(r)?;
        let req = ctx.inputs.request(r)?;
        ctx.generator.generate_into(&req, &mut out[..need], &mut |_| {}).map_err(failure)?;
        if r.rigid {
            ctx.inputs.make_rigid(&mut out[..need])?;
        }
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

/// Begin generating `request` chunk by chunk on `ctx`. The request is checked whole first
/// (steps, η, guidance, condition, known parts, length): a refused one leaves a stream under
/// way running; an accepted one ends it and starts anew at frame 0. Each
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
        // a stream under way reads the condition buffers: the new request's go into fresh
        // ones, and the old come back if it is refused (see `mofusion_stream_change`)
        ctx.inputs.check_rigid(r)?;
        let saved = ctx.stream.is_some().then(|| ctx.inputs.take_condition_buffers());
        let begun = match ctx.inputs.request(r) {
            // `begin` refuses before it touches anything a running stream reads
            Ok(mut req) => match ctx.generator.begin(&req) {
                Ok(state) => {
                    // the known parts are copied by `begin`; the condition lives in the
                    // context's buffers, the model, or (features) the caller's memory, all of
                    // which outlive the stream
                    req.known = None;
                    Ok((state, std::mem::transmute::<Request<'_>, Request<'static>>(req)))
                }
                Err(e) => Err(failure(e)),
            },
            Err(e) => Err(e),
        };
        match begun {
            Ok((state, request)) => {
                ctx.stream = Some(Active { state, request, rigid: r.rigid });
                Ok(())
            }
            Err(e) => {
                if let Some(b) = saved {
                    ctx.inputs.restore_condition_buffers(b);
                }
                Err(e)
            }
        }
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
            // a buffer too small is found before the window runs: the stream waits for a larger one
            Err(e @ GenerateError::Request { field: "out", .. }) => Err(failure(e)),
            Ok(Some(range)) => {
                if active.rigid {
                    let written = range.len() * 3 * ctx.inputs.model.core_config().joints();
                    ctx.inputs.make_rigid(&mut out[..written])?;
                }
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

/// Change the condition (prompt, text, music, features), the sampler (steps, η) and the
/// guidance of the stream under way on `ctx` from its next chunk on. The next window holds the
/// last frames already generated through the overlap mask, so the motion goes on from where it
/// is, without a jump. The stream's length, seed, known parts and `rigid` stay those of its
/// `mofusion_stream_begin` (`request`'s are not read). A refused change (a bad prompt, NaN
/// guidance, …) returns its status and leaves the stream running as it was. The request's
/// `features` (if any) must stay valid until the stream ends.
///
/// # Safety
/// As for `mofusion_stream_begin`.
#[no_mangle]
pub unsafe extern "C" fn mofusion_stream_change(
    ctx: *mut mofusion_context,
    request: *const mofusion_request,
) -> mofusion_status {
    guard(|| {
        let ctx = non_null_mut(ctx, "ctx")?;
        let r = non_null(request, "request")?;
        let Some(active) = ctx.stream.as_ref() else {
            return fail(MOFUSION_ERROR_STATE, "no stream under way on this context (mofusion_stream_begin)");
        };
        let frames = active.request.frames;
        // the new condition is read at the stream's length (at most the context's max_seconds: a u32)
        let r = mofusion_request {
            frames: frames as u32,
            known_positions: std::ptr::null(),
            known_mask: std::ptr::null(),
            ..*r
        };
        // the running request points into the context's condition buffers: the new condition
        // goes into fresh ones, and the old are put back if the change is refused (moving a
        // Vec keeps its heap buffer where it is, so the running request stays valid)
        let saved = ctx.inputs.take_condition_buffers();
        let checked = match ctx.inputs.request(&r) {
            Ok(mut req) => {
                req.known = None;
                match ctx.generator.check_change(&active.request, &req) {
                    Ok(()) => Ok(std::mem::transmute::<Request<'_>, Request<'static>>(req)),
                    Err(e) => Err(failure(e)),
                }
            }
            Err(e) => Err(e),
        };
        match checked {
            Ok(req) => {
                let active = ctx.stream.as_mut().expect("checked above");
                active.request = Request { seed: active.request.seed, ..req };
                drop(saved);
                Ok(())
            }
            Err(e) => {
                ctx.inputs.restore_condition_buffers(saved);
                Err(e)
            }
        }
    })
}

/// End the stream under way on `ctx`, if any (its remaining frames are not generated). Safe to
/// call with no stream, or with `ctx` NULL.
///
/// # Safety
/// `ctx` NULL or valid and not used by another thread during the call.
#[no_mangle]
pub unsafe extern "C" fn mofusion_stream_end(ctx: *mut mofusion_context) {
    if let Some(ctx) = ctx.as_mut() {
        ctx.stream = None;
    }
}
