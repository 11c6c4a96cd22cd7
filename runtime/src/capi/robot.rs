//! Robots: a stream's chunks as a robot's root pose and joint angles at its control rate.

use super::model::mofusion_model;
use super::mofusion_status::{self, *};
use super::run::mofusion_chunk;
use super::{fail, guard, non_null, non_null_mut, Failure};
use crate::model::config::Skeleton;
use crate::robot::{Mapping, Robot, RobotStream};
use std::ffi::{c_char, CStr, CString};

/// A robot and the retargeting of one stream on it (opaque): the last control frame's
/// solution is kept from chunk to chunk. One stream at a time; not shared between threads
/// during a call.
pub struct mofusion_robot {
    stream: RobotStream,
    robot: Robot,
    mapping: Mapping,
    skeleton: Skeleton,
    fps: f64,
    rate: f64,
    max_chunk_frames: usize,
    names: Vec<CString>,
}

/// One of a robot's moving joints (`mofusion_robot_get_joint`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mofusion_robot_joint {
    /// The URDF joint name (NUL-terminated), owned by the robot: valid until
    /// `mofusion_robot_free`.
    pub name: *const c_char,
    /// Position limits (rad, or m for a prismatic joint); ±infinity for a continuous joint.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit (rad/s or m/s): no control frame moves the joint faster.
    pub velocity: f64,
}

unsafe fn text<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    let p = non_null(p, what)?;
    CStr::from_ptr(p).to_str().or_else(|_| fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("`{what}` is not UTF-8")))
}

fn robot_failure(e: crate::robot::RobotError) -> Failure {
    let status = if e.0.starts_with("cannot read") { MOFUSION_ERROR_IO } else { MOFUSION_ERROR_INVALID_ARGUMENT };
    Failure(status, e.0)
}

/// Load a robot for `model`'s motion into `*out`: `robot` is `"g1"` or `"h1"` (built in) or a
/// URDF path; `mapping` a mapping-file path (`docs/ROBOTS.md`) or NULL for the built-in one;
/// `rate_hz` the control rate (1–1000); `max_chunk_frames` the longest chunk it will be given
/// (`mofusion_context_max_chunk_frames`). Every buffer is allocated here.
///
/// # Safety
/// `model` NULL or valid; `robot` NULL or a NUL-terminated string; `mapping` NULL or a
/// NUL-terminated string; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_load(
    model: *const mofusion_model,
    robot: *const c_char,
    mapping: *const c_char,
    rate_hz: f64,
    max_chunk_frames: usize,
    out: *mut *mut mofusion_robot,
) -> mofusion_status {
    guard(|| {
        let out = non_null_mut(out, "out")?;
        *out = std::ptr::null_mut();
        let m = non_null(model, "model")?;
        let r = Robot::open(text(robot, "robot")?).map_err(robot_failure)?;
        let map = match mapping.is_null() {
            true => Mapping::built_in(&r).ok_or_else(|| {
                Failure(MOFUSION_ERROR_INVALID_ARGUMENT, format!("robot `{}` has no built-in mapping", r.name))
            })?,
            false => Mapping::read(std::path::Path::new(text(mapping, "mapping")?)).map_err(robot_failure)?,
        };
        let skeleton = m.model.config.file.skeleton.clone();
        let fps = m.model.core_config().fps;
        let stream = RobotStream::new(&r, &map, &skeleton, fps, rate_hz, max_chunk_frames).map_err(robot_failure)?;
        let names = r.joints.iter().map(|j| CString::new(j.name.as_str()).unwrap_or_default()).collect();
        *out = Box::into_raw(Box::new(mofusion_robot {
            stream,
            robot: r,
            mapping: map,
            skeleton,
            fps,
            rate: rate_hz,
            max_chunk_frames,
            names,
        }));
        Ok(())
    })
}

/// Free a robot (NULL is fine).
///
/// # Safety
/// `robot` NULL or from `mofusion_robot_load`, not used after.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_free(robot: *mut mofusion_robot) {
    if !robot.is_null() {
        drop(Box::from_raw(robot));
    }
}

/// The robot's moving joints (a control frame is 7 + this many doubles).
///
/// # Safety
/// `robot` NULL (0) or valid.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_joints(robot: *const mofusion_robot) -> usize {
    robot.as_ref().map_or(0, |r| r.names.len())
}

/// The most control frames one chunk gives: `out` of `mofusion_robot_retarget` holds this
/// many × (7 + joints) doubles.
///
/// # Safety
/// `robot` NULL (0) or valid.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_max_frames(robot: *const mofusion_robot) -> usize {
    robot.as_ref().map_or(0, |r| r.stream.max_out_frames())
}

/// Joint `index` of the robot into `*out` (its order is the control frame's).
///
/// # Safety
/// `robot` NULL or valid; `out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_get_joint(
    robot: *const mofusion_robot,
    index: usize,
    out: *mut mofusion_robot_joint,
) -> mofusion_status {
    guard(|| {
        let r = non_null(robot, "robot")?;
        let out = non_null_mut(out, "out")?;
        let Some(j) = r.robot.joints.get(index) else {
            return fail(MOFUSION_ERROR_INVALID_ARGUMENT, format!("joint {index}: the robot has {}", r.names.len()));
        };
        *out = mofusion_robot_joint {
            name: r.names[index].as_ptr(),
            lower: j.lower,
            upper: j.upper,
            velocity: j.velocity,
        };
        Ok(())
    })
}

/// Retarget the stream chunk `chunk` (as `mofusion_stream_next` filled it) whose positions
/// are the `positions_len` floats at `positions` into control frames at `out` (`out_len`
/// doubles; `mofusion_robot_max_frames` × (7 + joints) suffice): each frame the root position
/// (m, z up, x forward), its unit quaternion `w x y z`, then the joint angles. The number of
/// frames written goes to `*frames_out`. Chunks must come in order from the stream's first;
/// `mofusion_robot_reset` before another stream. Allocates nothing.
///
/// # Safety
/// `robot` NULL or valid; `chunk` NULL or valid; `positions` NULL or `positions_len` readable
/// floats; `out` NULL or `out_len` writable doubles; `frames_out` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_retarget(
    robot: *mut mofusion_robot,
    chunk: *const mofusion_chunk,
    positions: *const f32,
    positions_len: usize,
    out: *mut f64,
    out_len: usize,
    frames_out: *mut usize,
) -> mofusion_status {
    guard(|| {
        let r = non_null_mut(robot, "robot")?;
        let c = non_null(chunk, "chunk")?;
        let frames_out = non_null_mut(frames_out, "frames_out")?;
        *frames_out = 0;
        if positions.is_null() {
            return fail(MOFUSION_ERROR_NULL_POINTER, "`positions` is NULL");
        }
        if out.is_null() {
            return fail(MOFUSION_ERROR_NULL_POINTER, "`out` is NULL");
        }
        let need = c.frames * r.skeleton.names.len() * 3;
        if positions_len < need {
            return fail(
                MOFUSION_ERROR_INVALID_ARGUMENT,
                format!("`positions` holds {positions_len} floats; the chunk's {} frames need {need}", c.frames),
            );
        }
        if c.frames == 0 {
            return Ok(());
        }
        let positions = std::slice::from_raw_parts(positions, need);
        let out = std::slice::from_raw_parts_mut(out, out_len);
        *frames_out = r.stream.chunk(c.start, positions, out).map_err(|e| {
            let status = if e.0.starts_with("`out` holds") {
                MOFUSION_ERROR_BUFFER_TOO_SMALL
            } else {
                MOFUSION_ERROR_INVALID_ARGUMENT
            };
            Failure(status, e.0)
        })?;
        Ok(())
    })
}

/// Forget the last stream: the next chunk given must be a new stream's first.
///
/// # Safety
/// `robot` NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn mofusion_robot_reset(robot: *mut mofusion_robot) -> mofusion_status {
    guard(|| {
        let r = non_null_mut(robot, "robot")?;
        r.stream = RobotStream::new(&r.robot, &r.mapping, &r.skeleton, r.fps, r.rate, r.max_chunk_frames)
            .map_err(robot_failure)?;
        Ok(())
    })
}
