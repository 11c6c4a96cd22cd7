//! A `#![no_std] #![no_main]` program over `mofusion-core`: no std, no allocator, libc's
//! start files only to be started. Exits 0 when the denoiser ran and gave finite output.
#![no_std]
#![no_main]

use mofusion_core::plan::Workspace;
use mofusion_core::{Conditioning, Config, Error, NoProbe, Plan, Role, Scalar, UNet, Weight, WeightSource};

/// Zero weights, as long as the largest tensor of `tiny` (64 × 64 × 5).
static ZEROS: [f32; 20480] = [0.0; 20480];

struct Zeros;

impl WeightSource<'static> for Zeros {
    fn tensor(&mut self, name: &str, shape: &[usize], _role: Role) -> Result<Weight<'static>, Error> {
        let n: usize = shape.iter().product();
        match ZEROS.get(..n) {
            Some(s) => Ok(Weight::F32(s)),
            None => Err(Error::MissingTensor { name: mofusion_core::error::name(name) }),
        }
    }
}

const FRAMES: usize = 16;
const WORKSPACE: usize = 8192;

fn run() -> Result<bool, Error> {
    let cfg = Config::tiny(Conditioning::None);
    let unet = UNet::load(&cfg, &mut Zeros)?;
    let plan = Plan::new(&cfg, FRAMES, 0)?;
    let mut buf = [0.0f32; WORKSPACE];
    let mut ws = Workspace::new(plan, &mut buf)?;
    let x_t = [0.5f32; FRAMES * 63];
    let mut eps = [1.0f32; FRAMES * 63];
    unet.set_context(&Scalar, &mut ws, None, &mut NoProbe)?;
    unet.denoise(&Scalar, &mut ws, &x_t, FRAMES, 10, &mut eps, &mut NoProbe)?;
    // zero weights and zero biases: ε̂ is exactly 0
    Ok(eps.iter().all(|&e| e == 0.0))
}

#[no_mangle]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    match run() {
        Ok(true) => 0,
        Ok(false) => 2,
        Err(_) => 1,
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

// libc provides the start files that call `main`, and `memcpy`/`memset`.
#[link(name = "c")]
extern "C" {}

/// The precompiled `core` of a hosted target names the unwinding personality even with
/// `panic = "abort"`; nothing ever calls it here.
#[no_mangle]
pub extern "C" fn rust_eh_personality() {}
