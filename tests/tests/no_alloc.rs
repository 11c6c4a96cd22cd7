//! The denoiser allocates nothing once the workspace exists: a counting global allocator
//! watches this thread while `set_context` and `denoise` run on the committed `tiny` models.

use mofusion_core::plan::Workspace;
use mofusion_core::{Context, NoProbe, Plan, Scalar};
use mofusion_runtime::Model;
use mofusion_tests::{reference_dir, Vectors};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if WATCHING.with(|w| w.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made on this thread while `f` runs.
fn allocations_in(f: impl FnOnce()) -> usize {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    WATCHING.with(|w| w.set(true));
    f();
    WATCHING.with(|w| w.set(false));
    ALLOCATIONS.load(Ordering::SeqCst)
}

#[test]
fn counter_sees_an_allocation() {
    // the instrument itself works: a Vec inside the window is counted
    let n = allocations_in(|| {
        let v = vec![1u8; 64];
        std::hint::black_box(v);
    });
    assert_eq!(n, 1);
}

#[test]
fn denoiser_allocates_nothing() {
    for kind in ["none", "audio", "text"] {
        let dir = reference_dir();
        let model = Model::load(dir.join(format!("tiny-{kind}.safetensors"))).unwrap();
        let v = Vectors::read(&dir.join(format!("tiny-{kind}-120.safetensors"))).unwrap();
        let cfg = model.core_config();
        let unet = model.unet().unwrap();
        let (frames, tokens) = (v.shape("input.x_t")[0], v.shape("input.context")[0]);
        let mask: Vec<bool> = v.get("input.mask").iter().map(|&m| m != 0.0).collect();
        let plan = Plan::new(cfg, frames, tokens).unwrap();
        let mut buf = vec![0.0f32; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let mut eps = vec![0.0f32; frames * cfg.channels];
        let context = (tokens > 0).then(|| Context { features: v.get("input.context"), tokens, mask: Some(&mask) });
        let n = allocations_in(|| {
            unet.set_context(&Scalar, &mut ws, context, &mut NoProbe).unwrap();
            for t in [999, 500, 0] {
                unet.denoise(&Scalar, &mut ws, v.get("input.x_t"), frames, t, &mut eps, &mut NoProbe).unwrap();
            }
        });
        assert_eq!(n, 0, "tiny-{kind}: {n} allocations inside set_context + 3 denoiser calls");
        assert!(eps.iter().all(|e| e.is_finite()) && eps.iter().any(|&e| e != 0.0));
    }
}

#[test]
fn guided_editing_sampler_allocates_nothing() {
    use mofusion_core::diffusion::{sample, Known, Method, NoTrace, Sampling};
    use mofusion_core::{Rng, Spacing};
    let dir = reference_dir();
    let model = Model::load(dir.join("tiny-audio.safetensors")).unwrap();
    let cfg = model.core_config();
    let unet = model.unet().unwrap();
    let (frames, tokens) = (32, 34);
    let plan = Plan::sampling(cfg, frames, tokens, true).unwrap();
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let feats = vec![-3.0f32; tokens * 80];
    let x0 = vec![0.25f32; frames * 63];
    let mask: Vec<bool> = (0..frames * 63).map(|i| i < 8 * 63).collect();
    let mut x = vec![0.0f32; frames * 63];
    let s = Sampling {
        method: Method::Ddim { steps: 10, eta: 1.0, spacing: Spacing::Leading },
        guidance: 2.5,
        known: Some(Known { x0: &x0, mask: &mask }),
    };
    let mut rng = Rng::new(5);
    let n = allocations_in(|| {
        unet.set_context(&Scalar, &mut ws, Some(Context { features: &feats, tokens, mask: None }), &mut NoProbe)
            .unwrap();
        unet.set_null_context(&Scalar, &mut ws, tokens, None).unwrap();
        sample(&unet, &Scalar, &mut ws, frames, &s, &mut rng, &mut x, &mut NoTrace).unwrap();
    });
    assert_eq!(n, 0, "{n} allocations inside a guided, masked DDIM-10 run");
    assert_eq!(&x[..8 * 63], &x0[..8 * 63]);
}
