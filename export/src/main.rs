//! `mofusion-export`: PyTorch checkpoints → model files, and the proof that the numbers held.

use clap::{Parser, Subcommand};
use mofusion_export::checkpoint::{self, Checkpoint};
use mofusion_export::convert::{convert, parse_rules, write_atomic, WeightType};
use mofusion_export::{spec_report, verify};
use mofusion_runtime::Model;
use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "mofusion-export", version, about = "Convert, quantise and verify MoFusion models")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every tensor (name, shape, role) a model config implies, in load order.
    Spec {
        /// A config JSON file (the `config` entry of a model file's metadata).
        config: PathBuf,
    },
    /// Every tensor of a checkpoint (name, dtype, shape) and where the state_dict was found.
    Inspect {
        /// `.pt`, `.pth`, `.ckpt` (torch.save zip) or `.safetensors`.
        checkpoint: PathBuf,
        /// The key the state_dict is nested under (default: the first of ema,
        /// model_state_dict, state_dict, model that holds one).
        #[arg(long)]
        key: Option<String>,
    },
    /// Write a model file from a checkpoint and a config, checking every tensor.
    Convert {
        checkpoint: PathBuf,
        #[arg(long)]
        config: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// Weight matrices and kernels as f32, f16 or int8 (per-output-channel scales).
        #[arg(long, default_value = "f32")]
        dtype: String,
        #[command(flatten)]
        int8: Int8Args,
        /// Rename rules, one `FROM -> TO` a line, for checkpoints whose module names differ.
        #[arg(long)]
        map: Option<PathBuf>,
        #[arg(long)]
        key: Option<String>,
    },
    /// Re-store an f32 model file's matrices as f16 or int8 (scale rule, tensors kept in f16),
    /// keeping its statistics, prompt bank and config.
    #[command(
        after_help = "Example: mofusion-export quantise model-f32.safetensors -o model-int8.safetensors --dtype int8 --int8-scale mse --keep-f16 init_conv.,final_conv."
    )]
    Quantise {
        model: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        #[arg(long, default_value = "int8")]
        dtype: String,
        #[command(flatten)]
        int8: Int8Args,
    },
    /// Write a text-encoder file from a BERT (Hugging Face) or CLIP (open_clip) checkpoint.
    TextEncoder {
        checkpoint: PathBuf,
        /// `bert` (all-MiniLM-L6-v2 and other BertModels) or `clip` (open_clip text tower).
        #[arg(long)]
        arch: String,
        /// Attention heads (not readable from the shapes): 12 for MiniLM-L6, 8 for CLIP ViT-B/32.
        #[arg(long)]
        heads: usize,
        /// LayerNorm epsilon (default: 1e-12 for BERT, 1e-5 for CLIP).
        #[arg(long)]
        eps: Option<f64>,
        #[arg(short, long)]
        output: PathBuf,
        #[arg(long, default_value = "f32")]
        dtype: String,
        /// The tokenizer to store with it: `vocab.txt` (BERT) or `bpe_simple_vocab_16e6.txt(.gz)` (CLIP).
        #[arg(long)]
        vocab: Option<PathBuf>,
    },
    /// Store the text-encoder features of prompts (one a line of PROMPTS) in a text model file.
    PromptBank {
        model: PathBuf,
        #[arg(long)]
        text_encoder: PathBuf,
        #[arg(long)]
        prompts: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Compare a model file with reference vectors of the PyTorch reference
    /// (`export/python/dump_reference.py --checkpoint`); exits 1 above the tolerance.
    #[command(after_help = "Example: mofusion-export verify model-int8.safetensors --reference target/ship/ref")]
    Verify {
        model: PathBuf,
        /// Reference vector files (dump_reference.py --checkpoint), or folders of them: each a
        /// case (frames, timestep); every one is checked and the worst reported.
        #[arg(long, num_args = 1.., required = true)]
        reference: Vec<PathBuf>,
    },
}

fn inspect(ck: &Checkpoint) -> String {
    let mut s = String::new();
    let nesting = if ck.nesting.is_empty() { "top level".to_string() } else { ck.nesting.join(" → ") };
    let _ = writeln!(s, "format     {}", ck.format);
    let _ = writeln!(
        s,
        "state_dict {nesting}{}",
        if ck.stripped_module_prefix { ", `module.` prefix stripped" } else { "" }
    );
    if !ck.skipped.is_empty() {
        let _ = writeln!(s, "skipped    {} non-tensor entries: {}", ck.skipped.len(), ck.skipped.join(", "));
    }
    let mut total = 0usize;
    for (name, t) in &ck.tensors {
        total += t.shape.iter().product::<usize>();
        let _ = writeln!(s, "{name} {} {:?}", t.dtype, t.shape);
    }
    let _ = writeln!(s, "{} tensors, {total} values", ck.tensors.len());
    s
}

/// The largest config JSON and prompts list read (bytes): far beyond any real one.
const MAX_TEXT_FILE: u64 = 16 << 20;

/// `path` as text, refused by name when it is larger than `limit` bytes (checked before
/// reading; a file that grows is cut at the length it had) or not a regular file.
fn read_text(path: &std::path::Path, limit: u64) -> Result<String, String> {
    let cannot = |e: std::io::Error| format!("cannot read {}: {e}", path.display());
    let too_big = || format!("{}: larger than {limit} bytes (not a config, rules or prompts file?)", path.display());
    if std::fs::metadata(path).map_err(cannot)?.len() > limit {
        return Err(too_big());
    }
    let bytes = mofusion_runtime::read::read_capped(path, limit).map_err(cannot)?;
    String::from_utf8(bytes).map_err(|e| format!("{}: not UTF-8 text ({})", path.display(), e.utf8_error()))
}

fn run(cli: Cli) -> Result<(String, bool), String> {
    match cli.command {
        Command::Spec { config } => {
            let json = read_text(&config, MAX_TEXT_FILE)?;
            Ok((spec_report(&json).map_err(|e| format!("{}: {e}", config.display()))?, true))
        }
        Command::Inspect { checkpoint, key } => {
            let ck =
                checkpoint::read(&checkpoint, key.as_deref()).map_err(|e| format!("{}: {e}", checkpoint.display()))?;
            Ok((inspect(&ck), true))
        }
        Command::Quantise { model, output, dtype, int8 } => {
            let q = int8.quantisation(&dtype)?;
            let bytes = mofusion_runtime::read::read_capped(&model, mofusion_runtime::read::MAX_MODEL_BYTES)
                .map_err(|e| format!("cannot read {}: {e}", model.display()))?;
            let out =
                mofusion_export::requantise::requantise(&bytes, &q).map_err(|e| format!("{}: {e}", model.display()))?;
            write_atomic(&output, &out).map_err(|e| e.to_string())?;
            Ok((format!("{}: {} weights, {} bytes\n", output.display(), dtype, out.len()), true))
        }
        Command::Convert { checkpoint, config, output, dtype, int8, map, key } => {
            convert_command(checkpoint, config, output, dtype, int8, map, key)
        }
        Command::TextEncoder { checkpoint, arch, heads, eps, output, dtype, vocab } => {
            text_encoder_command(checkpoint, arch, heads, eps, output, dtype, vocab)
        }
        Command::PromptBank { model, text_encoder, prompts, output } => {
            prompt_bank_command(model, text_encoder, prompts, output)
        }
        Command::Verify { model, reference } => verify_command(model, reference),
    }
}

/// `convert`: convert a checkpoint into a model file.
fn convert_command(
    checkpoint: PathBuf,
    config: PathBuf,
    output: PathBuf,
    dtype: String,
    int8: Int8Args,
    map: Option<PathBuf>,
    key: Option<String>,
) -> Result<(String, bool), String> {
    let quantisation = int8.quantisation(&dtype)?;
    let json = read_text(&config, MAX_TEXT_FILE)?;
    let rules = match &map {
        Some(p) => {
            let text = read_text(p, mofusion_export::convert::MAX_RULES_FILE)?;
            parse_rules(&text).map_err(|e| format!("{}: {e}", p.display()))?
        }
        None => Vec::new(),
    };
    let ck = checkpoint::read(&checkpoint, key.as_deref()).map_err(|e| format!("{}: {e}", checkpoint.display()))?;
    let done = convert(&ck, &json, &quantisation, &rules).map_err(|e| e.to_string())?;
    write_atomic(&output, &done.bytes).map_err(|e| e.to_string())?;
    Ok((
        format!(
            "{}: {} tensors, {} weights, {} bytes\n",
            output.display(),
            done.tensors,
            done.weight_type.as_str(),
            done.bytes.len()
        ),
        true,
    ))
}

/// `text-encoder`: convert a text encoder checkpoint.
fn text_encoder_command(
    checkpoint: PathBuf,
    arch: String,
    heads: usize,
    eps: Option<f64>,
    output: PathBuf,
    dtype: String,
    vocab: Option<PathBuf>,
) -> Result<(String, bool), String> {
    let weight_type = WeightType::parse(&dtype).ok_or_else(|| format!("--dtype {dtype}: expected f32, f16 or int8"))?;
    let arch = match arch.as_str() {
        "bert" => mofusion_core::text::TextArch::Bert,
        "clip" => mofusion_core::text::TextArch::Clip,
        other => return Err(format!("--arch {other}: expected bert or clip")),
    };
    let ck = checkpoint::read(&checkpoint, None).map_err(|e| format!("{}: {e}", checkpoint.display()))?;
    let tokenizer = match &vocab {
        Some(p) => Some(mofusion_export::text_encoder::read_tokenizer(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let done = mofusion_export::text_encoder::convert_text(&ck, arch, heads, eps, weight_type, tokenizer.as_deref())
        .map_err(|e| e.to_string())?;
    write_atomic(&output, &done.bytes).map_err(|e| e.to_string())?;
    Ok((format!("{}: {} tensors, {} weights\n", output.display(), done.tensors, done.weight_type.as_str()), true))
}

/// `prompt-bank`: add a prompt bank (each prompt's features) to a model file.
fn prompt_bank_command(
    model: PathBuf,
    text_encoder: PathBuf,
    prompts: PathBuf,
    output: PathBuf,
) -> Result<(String, bool), String> {
    let text = mofusion_runtime::model::text_encoder::TextModel::load(&text_encoder)
        .map_err(|e| format!("{}: {e}", text_encoder.display()))?;
    let list = read_text(&prompts, MAX_TEXT_FILE)?;
    let list = mofusion_export::prompt_bank::read_prompts(list.as_bytes())
        .map_err(|e| format!("{}: {e}", prompts.display()))?;
    let bytes = mofusion_runtime::read::read_capped(&model, mofusion_runtime::read::MAX_MODEL_BYTES)
        .map_err(|e| format!("cannot read {}: {e}", model.display()))?;
    let (out, cut) = mofusion_export::prompt_bank::add_prompt_bank(&bytes, &text, &list)?;
    for (p, c) in list.iter().zip(&cut) {
        if *c {
            eprintln!("warning: prompt `{p}` was cut at the encoder's {} tokens", text.core_config().max_positions);
        }
    }
    write_atomic(&output, &out).map_err(|e| e.to_string())?;
    Ok((format!("{}: {} prompts in the bank\n", output.display(), list.len()), true))
}

/// `verify`: check a model file against PyTorch reference vectors, file by file, with the worst case over many.
fn verify_command(model: PathBuf, reference: Vec<PathBuf>) -> Result<(String, bool), String> {
    let m = Model::load(&model).map_err(|e| format!("{}: {e}", model.display()))?;
    let mut cases = Vec::new();
    for r in &reference {
        if r.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(r)
                .map_err(|e| format!("{}: {e}", r.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "safetensors"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(format!("{}: no .safetensors reference files", r.display()));
            }
            cases.extend(files);
        } else {
            cases.push(r.clone());
        }
    }
    let mut out = String::new();
    let mut all_pass = true;
    let mut worst: Option<(f64, f64, String)> = None;
    for case in &cases {
        let report = verify::verify(&m, case).map_err(|e| format!("{}: {e}", case.display()))?;
        if cases.len() > 1 {
            let _ = writeln!(out, "== {}", case.display());
        }
        out.push_str(&report.table());
        all_pass &= report.pass();
        let nmse = report.layers.iter().chain(std::iter::once(&report.eps)).map(|r| r.nmse).fold(0.0, f64::max);
        let rel = report.motion.map_or(f64::INFINITY, |mo| mo.relative());
        let w = worst.get_or_insert((0.0, 0.0, String::new()));
        if nmse > w.0 {
            *w = (nmse, w.1.max(rel), case.display().to_string());
        } else {
            w.1 = w.1.max(rel);
        }
    }
    if let (true, Some((nmse, rel, at))) = (cases.len() > 1, worst) {
        let verdict = if all_pass { "PASS" } else { "FAIL" };
        let _ = writeln!(
            out,
            "== {verdict} over {} cases: worst NMSE {nmse:.3e} ({at}), worst DDIM-20 motion {rel:.2e} of its spread",
            cases.len()
        );
    }
    Ok((out, all_pass))
}

/// The int8 options of `convert` and `quantise`.
#[derive(clap::Args, Debug)]
struct Int8Args {
    /// int8 scales: `max` (max-abs, nothing clipped) or `mse` (the clip minimising each
    /// channel's squared error).
    #[arg(long, default_value = "max")]
    int8_scale: String,
    /// With int8: tensors whose names start with one of these prefixes are stored in f16.
    #[arg(long, value_delimiter = ',')]
    keep_f16: Vec<String>,
}

impl Int8Args {
    fn quantisation(&self, dtype: &str) -> Result<mofusion_export::quantise::Quantisation, String> {
        let weight_type =
            WeightType::parse(dtype).ok_or_else(|| format!("--dtype {dtype}: expected f32, f16 or int8"))?;
        let scale = mofusion_export::quantise::ScaleRule::parse(&self.int8_scale)
            .ok_or_else(|| format!("--int8-scale {}: expected max or mse", self.int8_scale))?;
        Ok(mofusion_export::quantise::Quantisation { weight_type, scale, keep_f16: self.keep_f16.clone() })
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok((text, pass)) => {
            print!("{text}");
            if pass {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
