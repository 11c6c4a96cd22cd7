//! The C API's request: every field from the fuzzer's bytes (lengths kept within the buffers
//! the pointers name, as the API's contract asks), through `mofusion_generate` and a stream,
//! on one context of the `tiny-audio` model. Any status is fine; a crash, a hang or an abort
//! is not.
#![no_main]
use mofusion_runtime::capi::*;
use std::sync::{Mutex, OnceLock};

/// The context and its model, kept for the whole run (reachable, so not a leak).
struct Ctx(*mut mofusion_context, #[allow(dead_code)] *mut mofusion_model);
// SAFETY: the context is only used under the mutex, one call at a time
unsafe impl Send for Ctx {}

fn ctx() -> &'static Mutex<Ctx> {
    static C: OnceLock<Mutex<Ctx>> = OnceLock::new();
    C.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/reference/tiny-audio.safetensors\0");
        let (mut model, mut ctx) = (std::ptr::null_mut(), std::ptr::null_mut());
        let mut p = mofusion_context_default_params();
        p.max_seconds = 4.0;
        p.threads = 1;
        p.window_frames = 32;
        p.overlap_frames = 8;
        // SAFETY: a NUL-terminated path and valid out pointers
        unsafe {
            assert_eq!(
                mofusion_model_load(path.as_ptr().cast(), std::ptr::null(), &mut model),
                mofusion_status::MOFUSION_OK
            );
            assert_eq!(mofusion_context_new(model, &p, &mut ctx), mofusion_status::MOFUSION_OK);
        }
        Mutex::new(Ctx(ctx, model))
    })
}

struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u32(&mut self) -> u32 {
        let mut b = [0u8; 4];
        let n = self.0.len().min(4);
        b[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        u32::from_le_bytes(b)
    }
    fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let mut r = mofusion_default_request();
    r.seed = b.u32() as u64;
    r.frames = b.u32() % 160;
    r.seconds = b.f32();
    r.steps = b.u32() % 12;
    r.eta = b.f32();
    r.guidance = if b.u32() % 2 == 0 { 1.0 } else { b.f32() };
    r.condition = b.u32() % 6;
    let floats: Vec<f32> = (0..(b.u32() % 40_000) as usize).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
    let cut = (b.u32() as usize) % (floats.len() + 1);
    r.pcm = floats.as_ptr();
    r.pcm_len = cut;
    r.features = floats.as_ptr();
    r.feature_tokens = cut / 80;
    let joints = 21;
    let frames = r.frames.max(1) as usize;
    let known = vec![0.25f32; frames * joints * 3];
    let mask: Vec<u8> = (0..frames * joints).map(|i| (i % 7 == 0) as u8).collect();
    if b.u32() % 3 == 0 {
        r.known_positions = known.as_ptr();
        r.known_mask = mask.as_ptr();
    }
    let prompt = b"walk\0";
    r.prompt = prompt.as_ptr().cast();
    let out_len = (b.u32() as usize) % (200 * joints * 3);
    let mut out = vec![0.0f32; out_len.max(1)];
    let c = ctx().lock().unwrap();
    let mut written = 0usize;
    // SAFETY: every pointer names a live buffer at least as long as the length beside it
    unsafe {
        let _ = mofusion_generate(c.0, &r, out.as_mut_ptr(), out_len, &mut written);
        if mofusion_stream_begin(c.0, &r) == mofusion_status::MOFUSION_OK {
            let mut chunk = mofusion_chunk::default();
            for _ in 0..8 {
                if mofusion_stream_next(c.0, out.as_mut_ptr(), out_len, &mut chunk) != mofusion_status::MOFUSION_OK
                    || chunk.frames == 0
                {
                    break;
                }
            }
        }
    }
});
