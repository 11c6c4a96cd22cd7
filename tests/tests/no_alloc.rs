//! The denoiser and the sampler allocate nothing once the workspace exists: a counting global
//! allocator counts every allocation on every thread (the pool's workers included) while
//! `set_context`, `denoise` and `sample` run on the committed `tiny` models, for the scalar
//! backend and for `Threaded`, the one the `Generator` and the CLI use. The measuring tests
//! take one lock, so no other test of this binary allocates inside a window; the harness's
//! own thread can (it spawns the next test's thread when one ends), so each figure is the
//! fewest over [`TRIES`] windows: an allocation the code makes shows in every window.

use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Context, NoProbe, Plan, Scalar};
use mofusion_runtime::engine::gemm::Isa;
use mofusion_runtime::{Backend, Model, Threaded};
use mofusion_tests::{reference_dir, TinyCase, Vectors};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static MEASURING: AtomicBool = AtomicBool::new(false);
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn note() {
    if MEASURING.load(Ordering::SeqCst) {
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

/// Every test of this binary holds this for its whole run.
fn alone() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// Windows each figure is the fewest of.
const TRIES: usize = 3;

/// Allocations made on any thread while `f` runs, once, with no warm-up run.
fn allocations_in_once(f: impl FnOnce()) -> usize {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    MEASURING.store(true, Ordering::SeqCst);
    f();
    MEASURING.store(false, Ordering::SeqCst);
    ALLOCATIONS.load(Ordering::SeqCst)
}

/// Allocations made on any thread while `f` runs: the fewest over [`TRIES`] runs, after `f`
/// ran once unmeasured, so that one-time set-up — thread-locals, the pool's threads — is not
/// counted.
fn allocations_in(mut f: impl FnMut()) -> usize {
    f();
    (0..TRIES).map(|_| allocations_in_once(&mut f)).min().unwrap()
}

/// The scalar reference, and `Threaded` on 1, 2 and 4 threads with each instruction set's
/// kernels, plain and with `model`'s weights packed at load.
fn backends(model: &Model) -> Vec<(String, Box<dyn Compute + '_>)> {
    let mut v: Vec<(String, Box<dyn Compute>)> = vec![("scalar".into(), Box::new(Scalar))];
    for isa in Isa::available() {
        for threads in [1, 2, 4] {
            // leaked: the packed backend borrows it for the rest of the test
            let t: &'static Threaded = Box::leak(Box::new(Threaded::with_isa(threads, isa).unwrap()));
            v.push((format!("{} ×{threads}", isa.name()), Box::new(Threaded::with_isa(threads, isa).unwrap())));
            v.push((format!("{} ×{threads}, packed", isa.name()), t.for_model(model)));
        }
    }
    v
}

#[test]
fn counter_sees_allocations_on_every_thread() {
    let _alone = alone();
    // the instrument itself works: a Vec inside the window is counted, and so are those that
    // the pool's workers make
    let n = allocations_in(|| {
        let v = vec![1u8; 64];
        std::hint::black_box(v);
    });
    assert_eq!(n, 1);
    let pool = mofusion_runtime::engine::pool::Pool::new(4);
    let n = allocations_in(|| {
        pool.run(64, &|i| {
            std::hint::black_box(vec![i as u8; 16]);
        })
    });
    assert_eq!(n, 64);
}

#[test]
fn denoiser_allocates_nothing() {
    let _alone = alone();
    for kind in ["none", "audio", "text"] {
        let case = TinyCase::load(kind);
        let (v, model, frames, tokens, context) =
            (&case.vectors, &case.model, case.frames, case.tokens, case.context());
        let cfg = model.core_config();
        let unet = model.unet().unwrap();
        let plan = Plan::new(cfg, frames, tokens).unwrap();
        let mut buf = vec![0.0f32; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let mut eps = vec![0.0f32; frames * cfg.channels];
        for (name, cx) in backends(model) {
            let cx = &*cx;
            let n = allocations_in(|| {
                unet.set_context(cx, &mut ws, context, &mut NoProbe).unwrap();
                for t in [999, 500, 0] {
                    unet.denoise(cx, &mut ws, v.get("input.x_t"), frames, t, &mut eps, &mut NoProbe).unwrap();
                }
            });
            assert_eq!(n, 0, "tiny-{kind}, {name}: {n} allocations inside set_context + 3 denoiser calls");
            assert!(eps.iter().all(|e| e.is_finite()) && eps.iter().any(|&e| e != 0.0));
        }
    }
}

/// f16 and int8 weights (the fast backends dequantise them while packing) allocate nothing
/// either.
#[test]
fn quantised_denoisers_allocate_nothing() {
    use mofusion_export::convert::WeightType;
    use mofusion_export::quantise::Quantisation;
    let _alone = alone();
    let dir = reference_dir();
    let f32_file = std::fs::read(dir.join("tiny-text.safetensors")).unwrap();
    let v = Vectors::read(&dir.join("tiny-text-120.safetensors")).unwrap();
    for wt in [WeightType::F16, WeightType::Int8] {
        let bytes = mofusion_export::requantise::requantise(&f32_file, &Quantisation::plain(wt)).unwrap();
        let model = Model::from_bytes(&bytes).unwrap();
        let cfg = model.core_config();
        let unet = model.unet().unwrap();
        let (frames, tokens) = (v.shape("input.x_t")[0], v.shape("input.context")[0]);
        let plan = Plan::new(cfg, frames, tokens).unwrap();
        let mut buf = vec![0.0f32; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let mut eps = vec![0.0f32; frames * cfg.channels];
        let context = Some(Context { features: v.get("input.context"), tokens, mask: None });
        for (name, cx) in backends(&model) {
            let cx = &*cx;
            let n = allocations_in(|| {
                unet.set_context(cx, &mut ws, context, &mut NoProbe).unwrap();
                unet.denoise(cx, &mut ws, v.get("input.x_t"), frames, 500, &mut eps, &mut NoProbe).unwrap();
            });
            assert_eq!(n, 0, "tiny-text {} weights, {name}: {n} allocations", wt.as_str());
            assert!(eps.iter().all(|e| e.is_finite()) && eps.iter().any(|&e| e != 0.0));
        }
    }
}

#[test]
fn guided_editing_sampler_allocates_nothing() {
    let _alone = alone();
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
    for (name, cx) in backends(&model) {
        let cx = &*cx;
        let n = allocations_in(|| {
            let mut rng = Rng::new(5);
            unet.set_context(cx, &mut ws, Some(Context { features: &feats, tokens, mask: None }), &mut NoProbe)
                .unwrap();
            unet.set_null_context(cx, &mut ws, tokens, None).unwrap();
            sample(&unet, cx, &mut ws, frames, &s, &mut rng, &mut x, &mut NoTrace).unwrap();
        });
        assert_eq!(n, 0, "{name}: {n} allocations inside a guided, masked DDIM-10 run");
        assert_eq!(&x[..8 * 63], &x0[..8 * 63]);
    }
}

/// The generator's own loop (windows, known parts, heading, cross-fade) allocates nothing
/// once `reserve` has made room: a whole guided generation into a caller's buffer, and every
/// chunk of a stream.
#[test]
fn generation_into_a_buffer_and_stream_chunks_allocate_nothing() {
    use mofusion_core::{Method, Spacing};
    use mofusion_runtime::{Condition, Generator, GeneratorOptions, Request};
    let _alone = alone();
    let model = Model::load(reference_dir().join("tiny-audio.safetensors")).unwrap();
    let threaded = Threaded::new(2);
    let options = GeneratorOptions { window_frames: Some(32), overlap_frames: Some(8), ..Default::default() };
    let mut g = Generator::new(&model, &threaded, options).unwrap();
    g.reserve(100);
    let music: Vec<f32> = (0..200 * 80).map(|i| -4.0 + ((i * 7919) % 101) as f32 / 25.0).collect();
    let mut req = Request::new(100);
    req.method = Method::Ddim { steps: 10, eta: 0.5, spacing: Spacing::Trailing };
    req.guidance = 2.5;
    req.condition = Condition::Audio { mel: &music, tokens: 200 };
    let mut out = vec![0.0f32; 100 * 63];
    let n = allocations_in(|| g.generate_into(&req, &mut out, &mut |_| {}).unwrap());
    assert_eq!(n, 0, "{n} allocations inside generate_into");
    assert!(out.iter().all(|v| v.is_finite()) && out.iter().any(|&v| v != 0.0));
    let mut chunk = vec![0.0f32; g.max_chunk_frames() * 63];
    // per chunk, the fewest allocations over TRIES streams of the same request (the
    // generation above warmed everything up)
    let mut fewest: Vec<usize> = Vec::new();
    for _ in 0..TRIES {
        let mut stream = g.stream(req).unwrap();
        for c in 0.. {
            let mut got = None;
            let n = allocations_in_once(|| got = stream.next_chunk(&mut chunk).unwrap());
            match fewest.get_mut(c) {
                Some(f) => *f = (*f).min(n),
                None => fewest.push(n),
            }
            if got.is_none() {
                break;
            }
        }
    }
    assert_eq!(fewest, vec![0; 5], "allocations inside each stream chunk (4 chunks, then the end)");
}
