//! `mofusion bench`: how fast a model runs here: one denoiser step (p50, p95 of repeated
//! calls) and whole generations with the model's recommended sampler, then DDIM S = 10, 20,
//! 50 with and without guidance (median of `--repeat` runs), with frames per second, real-time factor, threads, weight types,
//! workspace bytes and the CPU features the kernels can use.

use super::Failure;
use clap::Args;
use mofusion::{Backend, Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Conditioning, Context, Method, NoProbe, Plan, Spacing};
use serde_json::json;
use std::fmt::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
#[command(after_help = "Examples:\n  mofusion bench\n  mofusion bench MODEL --threads 1 --frames 300 --json")]
pub struct BenchArgs {
    /// A model file (default: the shipped model).
    model: Option<PathBuf>,
    /// Threads (default: MOFUSION_THREADS, else one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    /// Frames of motion (default 300: 10 s at 30 fps).
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=18000))]
    frames: u32,
    /// Frames of the step figures (default: the window the generation runs, at most
    /// `--frames`); a longer step is one denoiser call over all of them, as a peer runtime
    /// given the same input would run it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=18000))]
    step_frames: Option<u32>,
    /// Denoiser calls for the step figures.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=10000))]
    steps: u32,
    /// Runs of each whole generation (the median is reported).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    repeat: u32,
    #[arg(long)]
    json: bool,
}

/// The CPU features the kernels can use, as detected at run time.
pub fn cpu_features() -> Vec<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut v = vec![];
        macro_rules! probe {
            ($($f:tt),*) => {$(if std::arch::is_x86_feature_detected!($f) { v.push($f); })*};
        }
        probe!("sse4.2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512vnni", "avxvnni");
        v
    }
    #[cfg(target_arch = "aarch64")]
    {
        let mut v = vec![];
        macro_rules! probe {
            ($($f:tt),*) => {$(if std::arch::is_aarch64_feature_detected!($f) { v.push($f); })*};
        }
        probe!("neon", "fp16", "dotprod", "i8mm", "sve");
        v
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        vec![]
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

pub fn run(a: BenchArgs) -> Result<String, Failure> {
    let path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let cfg = model.core_config();
    let threads = a.threads.map_or_else(mofusion::engine::threaded::default_threads, |n| n as usize);
    let threaded = Threaded::new(threads);
    let frames = a.frames as usize;
    let mut zeros = vec![];
    let condition = condition(&model, frames, &mut zeros)?;
    let step = step_figures(&model, &*threaded.for_model(&model), &a, condition)?;
    let (runs, workspace) = generations(&model, &threaded, condition, frames, a.repeat)?;
    let mut types: Vec<String> = model.tensors().values().map(|t| t.dtype.clone()).collect();
    types.sort();
    types.dedup();
    let (p50, p95) = (percentile(&step.ms, 0.5), percentile(&step.ms, 0.95));
    let report = json!({
        "model": path.display().to_string(), "threads": threads, "frames": frames, "window_frames": step.window,
        "weight_types": types, "cpu_features": cpu_features(), "kernels": threaded.isa().name(), "workspace_bytes": workspace,
        "step_ms": {"p50": p50, "p95": p95, "calls": step.ms.len()},
        "step_gflop": step.gflop, "step_gflops_at_p50": step.gflop / (p50 * 1e-3),
        "generations": runs,
    });
    if a.json {
        return Ok(format!("{report}\n"));
    }
    Ok(text(&report, frames as f64 / cfg.fps))
}

/// A condition of the model's kind for the figures: the first prompt of the bank, or zero
/// features (silence's log-mel for music) in `zeros`.
fn condition<'a>(model: &'a Model, frames: usize, zeros: &'a mut Vec<f32>) -> Result<Condition<'a>, Failure> {
    let cfg = model.core_config();
    Ok(match cfg.conditioning.kind {
        Conditioning::None => Condition::None,
        Conditioning::Text => match model.config.file.prompts.first() {
            Some(p) => {
                let (features, tokens) = model.prompt(p).map_err(|e| e.to_string())?;
                Condition::Text { features, tokens, mask: None }
            }
            None => {
                zeros.resize(cfg.conditioning.input_dim, 0.0);
                Condition::Text { features: zeros, tokens: 1, mask: None }
            }
        },
        Conditioning::Audio => {
            let tokens = cfg.tokens_covering(frames).max(1);
            zeros.resize(tokens * cfg.conditioning.input_dim, -10.0);
            Condition::Audio { mel: zeros, tokens }
        }
    })
}

/// One denoiser step's figures: its window, the sorted times of `--steps` calls after a
/// warm-up (ms), and its operations (GFLOP), counted once.
struct StepFigures {
    window: usize,
    ms: Vec<f64>,
    gflop: f64,
}

fn step_figures(model: &Model, cx: &dyn Compute, a: &BenchArgs, condition: Condition) -> Result<StepFigures, Failure> {
    let cfg = model.core_config();
    let frames = a.frames as usize;
    let window = match a.step_frames {
        Some(f) => (f as usize).next_multiple_of(cfg.frame_multiple()),
        None => model.config.file.window_frames.min(frames.next_multiple_of(cfg.frame_multiple())),
    };
    let unet = model.unet().map_err(|e| e.to_string())?;
    let (features, tokens) = match condition {
        Condition::Text { features, tokens, .. } => (features, tokens.min(cfg.tokens_for(window))),
        Condition::Audio { mel, tokens } => (mel, tokens.min(cfg.tokens_for(window))),
        Condition::None => (&[][..], 0),
    };
    let plan = Plan::new(cfg, window, tokens).and_then(Plan::with_frame_tables).map_err(|e| e.to_string())?;
    let budget = mofusion::model::config::memory_budget();
    if plan.bytes() > budget {
        return Err(format!(
            "a {window}-frame step plans {:.1} GB of workspace, above the {:.1} GB budget (MOFUSION_MEMORY_BUDGET_MB raises it)",
            plan.bytes() as f64 / 1e9,
            budget as f64 / 1e9
        )
        .into());
    }
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).map_err(|e| e.to_string())?;
    let ctx = (tokens > 0).then(|| Context {
        features: &features[..tokens * cfg.conditioning.input_dim],
        tokens,
        mask: None,
    });
    unet.set_context(cx, &mut ws, ctx, &mut NoProbe).map_err(|e| e.to_string())?;
    let x: Vec<f32> = (0..window * cfg.channels).map(|i| ((i as f32) * 0.618).sin()).collect();
    let mut eps = vec![0.0f32; x.len()];
    let mut ms = vec![];
    for i in 0..=a.steps {
        let t0 = Instant::now();
        unet.denoise(cx, &mut ws, &x, window, 500, &mut eps, &mut NoProbe).map_err(|e| e.to_string())?;
        if i > 0 {
            ms.push(t0.elapsed().as_secs_f64() * 1e3); // the first call warms up
        }
    }
    ms.sort_by(f64::total_cmp);
    let counter = mofusion::engine::flops::CountFlops::new(cx);
    unet.denoise(&counter, &mut ws, &x, window, 500, &mut eps, &mut NoProbe).map_err(|e| e.to_string())?;
    Ok(StepFigures { window, ms, gflop: counter.flops() as f64 * 1e-9 })
}

/// Whole generations of `frames` frames, the median of `repeat` runs each: the model's
/// recommended sampler first, then DDIM-10/20/50 with and without guidance; with the
/// generator's workspace bytes.
fn generations(
    model: &Model,
    threaded: &Threaded,
    condition: Condition,
    frames: usize,
    repeat: u32,
) -> Result<(Vec<serde_json::Value>, usize), Failure> {
    let cfg = model.core_config();
    let guided = cfg.conditioning.kind != Conditioning::None;
    let mut gen = Generator::new(model, threaded, GeneratorOptions { guidance: guided, ..Default::default() })
        .map_err(|e| e.to_string())?;
    let advice = model.config.sampler();
    let mut plans = vec![(advice.steps, advice.eta, advice.guidance, true)];
    for s in [10u32, 20, 50] {
        for w in if guided { vec![1.0f32, 2.5] } else { vec![1.0] } {
            if (s, 0.0, w) != (advice.steps, advice.eta, advice.guidance) {
                plans.push((s, 0.0, w, false));
            }
        }
    }
    let mut runs = vec![];
    for (s, eta, w, recommended) in plans {
        let mut req = Request::new(frames);
        req.method = Method::Ddim { steps: s, eta, spacing: Spacing::Trailing };
        req.guidance = w;
        req.condition = condition;
        let mut times = vec![];
        for r in 0..repeat {
            req.seed = r as u64;
            let t0 = Instant::now();
            gen.generate(&req).map_err(|e| e.to_string())?;
            times.push(t0.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        let seconds = frames as f64 / cfg.fps;
        runs.push(json!({"steps": s, "eta": eta, "guidance": w, "recommended": recommended, "seconds": median,
                       "frames_per_second": frames as f64 / median, "real_time_factor": seconds / median}));
    }
    Ok((runs, gen.workspace_bytes()))
}

/// The report as lines for a reader; `seconds` the generations' length of motion.
fn text(report: &serde_json::Value, seconds: f64) -> String {
    let list = |v: &serde_json::Value, sep: &str| {
        v.as_array().into_iter().flatten().filter_map(|x| x.as_str()).collect::<Vec<_>>().join(sep)
    };
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(0.0);
    let step = &report["step_ms"];
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} on {} thread(s); weights {}; CPU {}; kernels {}",
        report["model"].as_str().unwrap_or(""),
        report["threads"],
        list(&report["weight_types"], ", "),
        list(&report["cpu_features"], " "),
        report["kernels"].as_str().unwrap_or("")
    );
    let _ = writeln!(
        s,
        "one denoiser step, {} frames: p50 {:.2} ms, p95 {:.2} ms ({} calls); {:.3} GFLOP, {:.1} GFLOP/s",
        report["window_frames"],
        num(&step["p50"]),
        num(&step["p95"]),
        step["calls"],
        num(&report["step_gflop"]),
        num(&report["step_gflops_at_p50"])
    );
    let _ = writeln!(
        s,
        "generation of {} frames ({seconds:.1} s), workspace {} bytes:",
        report["frames"], report["workspace_bytes"]
    );
    for r in report["generations"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "  DDIM-{:<2} guidance {:<3}: {:8.1} ms, {:8.0} frames/s, {:6.1}× real time{}",
            r["steps"],
            r["guidance"].as_f64().unwrap_or(1.0),
            num(&r["seconds"]) * 1e3,
            num(&r["frames_per_second"]),
            num(&r["real_time_factor"]),
            if r["recommended"].as_bool() == Some(true) { " (the model's recommended sampler)" } else { "" }
        );
    }
    s
}
