//! The C interface: `include/mofusion.h` is generated from this module by cbindgen (see
//! `runtime/cbindgen.toml`; `runtime/tests/header.rs` fails when the committed header is
//! stale). Opaque handles, params structs returned by value, status codes with a per-thread
//! last error, every entry point behind a panic boundary; the generation code is the Rust
//! [`crate::Generator`]'s.
//!
//! Thread safety: a `mofusion_model` is read only and may be shared by any number of threads;
//! a `mofusion_context` (and its stream) is used by one thread at a time (one per thread).

#![allow(non_camel_case_types)]

mod context;
mod model;
mod request;
mod robot;
mod run;

pub use context::*;
pub use model::*;
pub use request::*;
pub use robot::*;
pub use run::*;

use std::cell::RefCell;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// What a call did. `MOFUSION_OK` is 0; every other value comes with a message from
/// `mofusion_last_error()`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum mofusion_status {
    /// Done.
    MOFUSION_OK = 0,
    /// A required pointer argument was null.
    MOFUSION_ERROR_NULL_POINTER = 1,
    /// A request or params field is out of range (NaN, 0 steps, an unknown prompt, …).
    MOFUSION_ERROR_INVALID_ARGUMENT = 2,
    /// A file could not be read.
    MOFUSION_ERROR_IO = 3,
    /// The model file is not a valid model (truncated, inconsistent, unsupported).
    MOFUSION_ERROR_MODEL = 4,
    /// The output buffer is too small; the message gives the size needed.
    MOFUSION_ERROR_BUFFER_TOO_SMALL = 5,
    /// The request is longer than the context was made for.
    MOFUSION_ERROR_EXCEEDS_CONTEXT = 6,
    /// The call does not fit the object's state (a stream chunk with no stream begun).
    MOFUSION_ERROR_STATE = 7,
    /// The generation failed while running.
    MOFUSION_ERROR_RUN = 8,
    /// A bug inside the library was caught at its boundary; the message says where.
    MOFUSION_ERROR_PANIC = 9,
}

use mofusion_status::*;

/// A failure inside the library: its status and message.
pub(crate) struct Failure(mofusion_status, String);

pub(crate) fn fail<T>(status: mofusion_status, message: impl Into<String>) -> Result<T, Failure> {
    Err(Failure(status, message.into()))
}

thread_local! {
    static LAST_ERROR: RefCell<Option<CString>> = const { RefCell::new(None) };
}

fn set_last_error(message: Option<String>) {
    let c = message.map(|m| CString::new(m.replace('\0', " ")).unwrap_or_default());
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Run an entry point: its status, the message kept for `mofusion_last_error`, panics caught.
pub(crate) fn guard(f: impl FnOnce() -> Result<(), Failure>) -> mofusion_status {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_last_error(None);
            MOFUSION_OK
        }
        Ok(Err(Failure(status, message))) => {
            set_last_error(Some(message));
            status
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            set_last_error(Some(format!("internal error (please report it): {what}")));
            MOFUSION_ERROR_PANIC
        }
    }
}

/// The library's version, e.g. "0.1.0" (a static string).
#[no_mangle]
pub extern "C" fn mofusion_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

/// A static English name of `status`, e.g. "buffer too small".
#[no_mangle]
pub extern "C" fn mofusion_status_string(status: mofusion_status) -> *const c_char {
    let s: &'static str = match status {
        MOFUSION_OK => "ok\0",
        MOFUSION_ERROR_NULL_POINTER => "null pointer\0",
        MOFUSION_ERROR_INVALID_ARGUMENT => "invalid argument\0",
        MOFUSION_ERROR_IO => "input/output error\0",
        MOFUSION_ERROR_MODEL => "invalid model file\0",
        MOFUSION_ERROR_BUFFER_TOO_SMALL => "buffer too small\0",
        MOFUSION_ERROR_EXCEEDS_CONTEXT => "request exceeds the context\0",
        MOFUSION_ERROR_STATE => "wrong state\0",
        MOFUSION_ERROR_RUN => "generation failed\0",
        MOFUSION_ERROR_PANIC => "internal error\0",
    };
    s.as_ptr() as *const c_char
}

/// The message of the last failed call on this thread (the same detail as the Rust error),
/// or NULL when the last call succeeded. Valid until the next call into the library on this
/// thread.
#[no_mangle]
pub extern "C" fn mofusion_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ref().map_or(std::ptr::null(), |c| c.as_ptr()))
}

/// `p` as a reference, or the null-pointer failure naming the argument.
///
/// # Safety
/// `p` is null or points to a valid `T`.
pub(crate) unsafe fn non_null<'a, T>(p: *const T, what: &str) -> Result<&'a T, Failure> {
    match p.as_ref() {
        Some(r) => Ok(r),
        None => fail(MOFUSION_ERROR_NULL_POINTER, format!("`{what}` is NULL")),
    }
}

/// `p` as a mutable reference, or the null-pointer failure naming the argument.
///
/// # Safety
/// `p` is null or points to a valid `T` no one else uses during the call.
pub(crate) unsafe fn non_null_mut<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T, Failure> {
    match p.as_mut() {
        Some(r) => Ok(r),
        None => fail(MOFUSION_ERROR_NULL_POINTER, format!("`{what}` is NULL")),
    }
}
