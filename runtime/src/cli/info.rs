//! `mofusion info`: what a model file holds, in a few lines a person can read.

use mofusion::Model;
use mofusion_core::{Conditioning, Plan};
use std::collections::BTreeMap;
use std::fmt::Write;

fn megabytes(bytes: usize) -> String {
    format!("{:.2} MB", bytes as f64 / 1e6)
}

/// The report of `mofusion info`, with the workspace planned for `frames` frames.
pub fn report(model: &Model, path: &str, frames: usize) -> Result<String, mofusion_core::Error> {
    let f = &model.config.file;
    let c = model.core_config();
    let mut s = String::new();
    let _ = writeln!(s, "model        {path} ({}, {} bytes)", megabytes(model.file_bytes()), model.file_bytes());
    let _ = writeln!(s, "name         {} ({} format {})", f.name, f.architecture, f.format_version);
    let root = f.skeleton.names.first().map(String::as_str).unwrap_or("?");
    let _ = writeln!(s, "motion       {} joints ({} channels), {} fps, root `{root}`", c.joints(), c.channels, c.fps);
    let _ = writeln!(
        s,
        "u-net        dim {}, mults {:?}, kernel {}, groups {}, heads {}, ffn ×{}; frames a multiple of {}",
        c.dim,
        c.mults,
        c.kernel,
        c.groups,
        c.heads,
        c.ffn_mult,
        c.frame_multiple()
    );
    let cond = &c.conditioning;
    let _ = match cond.kind {
        Conditioning::None => writeln!(s, "conditioning none (self-attention)"),
        Conditioning::Audio => writeln!(
            s,
            "conditioning audio: {} mel bands at {} tokens/s → context {}",
            cond.input_dim, cond.tokens_per_second, cond.context_dim
        ),
        Conditioning::Text => writeln!(
            s,
            "conditioning text: {} features of {} (≤ {} tokens) → context {}",
            cond.input_dim, c.text.encoder, c.text.max_tokens, cond.context_dim
        ),
    };
    let d = &c.diffusion;
    let _ = writeln!(
        s,
        "diffusion    T = {}, β linear from {} to {}, {}-prediction",
        d.steps,
        d.beta_start,
        d.beta_end,
        d.prediction.as_str()
    );
    let advice = model.config.sampler();
    let _ = writeln!(
        s,
        "sampler      DDIM-{}, η {}, guidance {} ({})",
        advice.steps,
        advice.eta,
        advice.guidance,
        if f.sampler.is_some() { "the file's recommendation" } else { "the default: the file names none" }
    );
    let _ =
        writeln!(s, "parameters   {} (denoiser), plus mean/std of {} channels", group(model.parameters()), c.channels);
    let mut types: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for t in model.tensors().values() {
        let e = types.entry(t.dtype.as_str()).or_default();
        e.0 += 1;
        e.1 += t.shape.iter().product::<usize>();
    }
    let list: Vec<String> = types.iter().map(|(k, (n, p))| format!("{k}: {n} tensors, {} values", group(*p))).collect();
    let _ = writeln!(s, "weight types {}", list.join("; "));
    if !f.prompts.is_empty() {
        let _ = writeln!(s, "prompt bank  {} prompts: {}", f.prompts.len(), f.prompts.join(", "));
    }
    let plan = Plan::new(c, frames, c.tokens_for(frames))?;
    let _ = writeln!(
        s,
        "workspace    {} for {} frames and {} context tokens",
        megabytes(plan.bytes()),
        plan.max_frames,
        plan.max_tokens
    );
    Ok(s)
}

/// `mofusion info --plan`: the sampling workspace for `frames` frames (rounded up to the
/// U-Net's multiple) and the context tokens the model takes, in floats and bytes, and as a
/// Rust constant.
pub fn plan(model: &Model, path: &str, frames: usize, guidance: bool) -> Result<String, mofusion_core::Error> {
    let c = model.core_config();
    let frames = frames.max(1).next_multiple_of(c.frame_multiple());
    let plan = Plan::sampling(c, frames, c.tokens_for(frames), guidance)?;
    let mut s = String::new();
    let _ = writeln!(s, "frames           {}", plan.max_frames);
    let _ = writeln!(s, "context tokens   {}", plan.max_tokens);
    let _ = writeln!(s, "items per call   {}", plan.batch);
    let _ = writeln!(s, "workspace floats {}", plan.floats);
    let _ = writeln!(s, "workspace bytes  {}", plan.bytes());
    let g = if guidance { " --guidance" } else { "" };
    let _ = writeln!(s, "// mofusion info {path} --plan --frames {frames}{g}");
    let _ = writeln!(s, "pub const WORKSPACE_FLOATS: usize = {};", plan.floats);
    Ok(s)
}

/// 1234567 → "1,234,567".
fn group(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn groups_thousands() {
        assert_eq!(super::group(448855), "448,855");
        assert_eq!(super::group(7), "7");
        assert_eq!(super::group(1000), "1,000");
    }
}
