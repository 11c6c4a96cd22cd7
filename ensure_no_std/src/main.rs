//! A `#![no_std] #![no_main]` program over `mofusion-core`: no std, no allocator, libc's
//! start files only to be started. It runs
//! - the self-test (`selftest.rs`: `tiny` with seeded weights, one denoiser call), and
//! - a whole DDIM-10 generation of the shipped int8 model, embedded with `include_bytes!` and
//!   read in place, from a static workspace (`generation.rs`),
//!
//! and exits 0 only when both match the host's numbers bit for bit (the generation) or to
//! 1e-6 (the self-test's sums); 1 when the core refused, 2 when the numbers differ, 3 on a
//! panic.
#![no_std]
#![no_main]

mod generation;
mod selftest;

use selftest::{CHANNELS, EPS_ABS_SUM, EPS_SUM, FRAMES, WORKSPACE};

fn close(a: f64, b: f64) -> bool {
    libm::fabs(a - b) <= 1e-6 * libm::fabs(b).max(1.0)
}

/// The model file, aligned for in-place f32 views.
#[repr(C, align(16))]
struct Aligned<T: ?Sized>(T);

static MODEL: &Aligned<[u8]> = &Aligned(*include_bytes!("../../models/bandai-text-int8.safetensors"));

/// The generation's buffers, sized at build time.
static mut GEN_WORKSPACE: [f32; generation::WORKSPACE] = [0.0; generation::WORKSPACE];
static mut GEN_CONFIG: [u8; generation::CONFIG_BYTES] = [0; generation::CONFIG_BYTES];
static mut GEN_X: [f32; generation::FRAMES * generation::CHANNELS] = [0.0; generation::FRAMES * generation::CHANNELS];
static mut GEN_MOTION: [f32; generation::FRAMES * generation::CHANNELS] =
    [0.0; generation::FRAMES * generation::CHANNELS];

#[no_mangle]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let mut workspace = [0.0f32; WORKSPACE];
    let mut eps = [0.0f32; FRAMES * CHANNELS];
    if selftest::run(&mut workspace, &mut eps).is_err() {
        return 1;
    }
    let (sum, abs) = selftest::sums(&eps);
    if !(close(sum, EPS_SUM) && close(abs, EPS_ABS_SUM) && abs > 0.0) {
        return 2;
    }
    // SAFETY: `main` is the only code that touches these statics, once, on one thread
    let (ws, config, x, motion) = unsafe {
        (
            &mut *core::ptr::addr_of_mut!(GEN_WORKSPACE),
            &mut *core::ptr::addr_of_mut!(GEN_CONFIG),
            &mut *core::ptr::addr_of_mut!(GEN_X),
            &mut *core::ptr::addr_of_mut!(GEN_MOTION),
        )
    };
    if generation::run(&MODEL.0, config, ws, x, motion).is_err() {
        return 1;
    }
    if generation::fnv(motion) == generation::MOTION_FNV {
        0
    } else {
        2
    }
}

extern "C" {
    fn _exit(code: i32) -> !;
}

/// A panic ends the process with status 3 at once (no unwinding, no hang).
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: `_exit` ends the process without running anything else
    unsafe { _exit(3) }
}

// libc provides the start files that call `main`, and `memcpy`/`memset`.
#[link(name = "c")]
extern "C" {}

/// The precompiled `core` of a hosted target names the unwinding personality even with
/// `panic = "abort"`; nothing ever calls it here.
#[no_mangle]
pub extern "C" fn rust_eh_personality() {}
