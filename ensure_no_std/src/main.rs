//! A `#![no_std] #![no_main]` program over `mofusion-core`: no std, no allocator, libc's
//! start files only to be started. It runs the self-test (`selftest.rs`: `tiny` with seeded
//! weights, one denoiser call) from a static workspace and exits 0 only when its ε̂ matches
//! the host's sums; 1 when the core refused, 2 when the numbers differ, 3 on a panic.
#![no_std]
#![no_main]

mod selftest;

use selftest::{CHANNELS, EPS_ABS_SUM, EPS_SUM, FRAMES, WORKSPACE};

fn close(a: f64, b: f64) -> bool {
    libm::fabs(a - b) <= 1e-6 * libm::fabs(b).max(1.0)
}

#[no_mangle]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let mut workspace = [0.0f32; WORKSPACE];
    let mut eps = [0.0f32; FRAMES * CHANNELS];
    if selftest::run(&mut workspace, &mut eps).is_err() {
        return 1;
    }
    let (sum, abs) = selftest::sums(&eps);
    if close(sum, EPS_SUM) && close(abs, EPS_ABS_SUM) && abs > 0.0 {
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
