//! One model shared by 8 threads, each with its own generator, generating at once: the bits of
//! the same requests run one after another. And a soak: 10,000 generations in one process with
//! the resident memory flat.

use mofusion_core::{Method, Spacing};
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use mofusion_tests::reference_dir;

/// The tests of this binary run one at a time (the soak measures the process's memory).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn alone() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn request(seed: u64, music: &[f32]) -> Request<'_> {
    let mut r = Request::new(64);
    r.seed = seed;
    r.method = Method::Ddim { steps: 5, eta: 0.5, spacing: Spacing::Trailing };
    r.guidance = 2.0;
    r.condition = Condition::Audio { mel: music, tokens: music.len() / 80 };
    r
}

#[test]
fn eight_threads_sharing_a_model_give_the_sequential_bits() {
    let _alone = alone();
    let model = Model::load(reference_dir().join("tiny-audio.safetensors")).unwrap();
    let music: Vec<f32> = (0..100 * 80).map(|i| -4.0 + ((i * 7919) % 101) as f32 / 25.0).collect();
    let backend = Threaded::new(1);
    let sequential: Vec<Vec<f32>> = (0..8)
        .map(|s| {
            let mut g = Generator::new(&model, &backend, GeneratorOptions::default()).unwrap();
            g.generate(&request(s, &music)).unwrap().positions
        })
        .collect();
    // all at once: each thread its own backend and generator over the one model
    let concurrent: Vec<Vec<f32>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..8u64)
            .map(|s| {
                let (model, music) = (&model, &music);
                scope.spawn(move || {
                    let backend = Threaded::new(2);
                    let mut g = Generator::new(model, &backend, GeneratorOptions::default()).unwrap();
                    (0..3).map(|_| g.generate(&request(s, music)).unwrap().positions).last().unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (s, (a, b)) in sequential.iter().zip(&concurrent).enumerate() {
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "seed {s}: other bits under concurrency");
    }
    assert_ne!(sequential[0], sequential[1], "different seeds give different motions");
}

/// Resident set size in bytes (Linux `/proc/self/statm`).
fn rss() -> usize {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    statm.split_whitespace().nth(1).unwrap().parse::<usize>().unwrap() * 4096
}

#[test]
fn ten_thousand_generations_keep_the_resident_memory_flat() {
    let _alone = alone();
    let model = Model::load(reference_dir().join("tiny-none.safetensors")).unwrap();
    let backend = Threaded::new(1);
    let mut g = Generator::new(&model, &backend, GeneratorOptions::default()).unwrap();
    g.reserve(16);
    let mut out = vec![0.0f32; 16 * model.core_config().channels];
    let mut req = Request::new(16);
    req.method = Method::Ddim { steps: 1, eta: 0.0, spacing: Spacing::Trailing };
    for i in 0..100 {
        req.seed = i;
        g.generate_into(&req, &mut out, &mut |_| {}).unwrap();
    }
    let before = rss();
    let started = std::time::Instant::now();
    for i in 0..10_000 {
        req.seed = i;
        g.generate_into(&req, &mut out, &mut |_| {}).unwrap();
    }
    let after = rss();
    println!(
        "10,000 generations in {:.1} s: resident {} KB before, {} KB after ({:+} KB)",
        started.elapsed().as_secs_f64(),
        before / 1024,
        after / 1024,
        (after as i64 - before as i64) / 1024
    );
    assert!(after <= before + 256 * 1024, "resident memory grew from {before} to {after} bytes");
    assert!(out.iter().all(|v| v.is_finite()));
}

/// The same soak through the C API's entry points (what a C controller calls).
#[test]
fn ten_thousand_generations_through_the_c_api_keep_the_resident_memory_flat() {
    use mofusion_runtime::capi::*;
    let _alone = alone();
    let path = std::ffi::CString::new(reference_dir().join("tiny-none.safetensors").to_str().unwrap()).unwrap();
    let (mut model, mut ctx) = (std::ptr::null_mut(), std::ptr::null_mut());
    let mut params = mofusion_context_default_params();
    params.max_seconds = 1.0;
    params.threads = 1;
    // SAFETY: valid pointers throughout; the handles are freed at the end
    unsafe {
        assert_eq!(mofusion_model_load(path.as_ptr(), std::ptr::null(), &mut model), mofusion_status::MOFUSION_OK);
        assert_eq!(mofusion_context_new(model, &params, &mut ctx), mofusion_status::MOFUSION_OK);
        let mut req = mofusion_default_request();
        req.frames = 16;
        req.steps = 1;
        let mut out = vec![0.0f32; 16 * 21 * 3];
        let mut run = |seed: u64| {
            req.seed = seed;
            let s = mofusion_generate(ctx, &req, out.as_mut_ptr(), out.len(), std::ptr::null_mut());
            assert_eq!(s, mofusion_status::MOFUSION_OK);
        };
        (0..100).for_each(&mut run);
        let before = rss();
        (0..10_000).for_each(&mut run);
        let after = rss();
        println!(
            "C API: 10,000 generations: resident {} KB before, {} KB after ({:+} KB)",
            before / 1024,
            after / 1024,
            (after as i64 - before as i64) / 1024
        );
        assert!(after <= before + 256 * 1024, "resident memory grew from {before} to {after} bytes");
        mofusion_context_free(ctx);
        mofusion_model_free(model);
    }
}
