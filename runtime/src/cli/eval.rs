//! `mofusion eval`: per motion, kinematic plausibility, foot slide per contact step, jitter
//! of the root and of the limbs, and the kinematic signature; against music, both Beat
//! Alignment Scores; against a reference set, FID_k/FID_g, Diversity and Multimodality
//! (`runtime/src/eval/`).

use super::Failure;
use clap::Args;
use mofusion::eval::{beats, contacts, features, kinematics, sets, Kinematics, Rig};
use mofusion::io::{audio, motion as motion_io};
use mofusion::Model;
use serde_json::{json, Value};
use std::fmt::Write;
use std::path::PathBuf;

#[derive(Args, Debug)]
#[command(
    after_help = "Examples:\n  mofusion eval walk.npy run.bvh --json\n  mofusion eval samples/ --reference ../shared/data/bandai-namco-1/data\n  mofusion eval dance.npy --music song.wav"
)]
pub struct EvalArgs {
    /// Motions: float32 `.npy` [frames, joints, 3] (or [K, frames, joints, 3]: K samples of one
    /// condition, for Multimodality), metres, y up, or `.bvh` with the model's joint names; a
    /// folder stands for its `.npy` and `.bvh` files.
    #[arg(required = true)]
    motions: Vec<PathBuf>,
    /// A reference set (real motion: files or folders) for FID_k, FID_g, Diversity and
    /// Multimodality (features normalised by the reference's mean and deviation), for the
    /// feet's planted heights (its 2nd percentile; without it, each motion's own), and for
    /// the signature's real spread.
    #[arg(long, num_args = 1..)]
    reference: Vec<PathBuf>,
    /// Music the motions were made for: both Beat Alignment Scores (AIST++/FACT's, Bailando's).
    #[arg(long)]
    music: Option<PathBuf>,
    /// The model whose skeleton and frame rate the motions have (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Units of BVH motions: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion::io::bvh::Units,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Figures whose worst motion is reported beside the mean (the largest is the worst).
const WORST: [&str; 5] = ["bone_std_mm", "bone_error_worst_mm", "foot_slide_worst_cm", "below_floor_cm", "jitter_m_s3"];

fn kin_json(k: &Kinematics) -> Value {
    // a figure the rig cannot give (no neck, no hands) is null, not NaN
    let mut j = json!({});
    for (name, v) in k.figures() {
        j[name] = if v.is_finite() { json!(v) } else { Value::Null };
    }
    j
}

fn row(j: &Value) -> String {
    let f = |k: &str| j[k].as_f64().map_or("–".to_string(), |v| format!("{v:.2}"));
    format!(
        "bone-length std {} mm, error {} mm (worst bone {}), asymmetry {} mm, foot slide {} cm a step (worst {}, {} \
         steps), below floor {} cm, jitter {} m/s³ (root {}, limbs {}); speed {} m/s, lean {}°, hand lift {} m, foot \
         lift {} m",
        f("bone_std_mm"),
        f("bone_error_mm"),
        f("bone_error_worst_mm"),
        f("asymmetry_mm"),
        f("foot_slide_cm"),
        f("foot_slide_worst_cm"),
        j["contact_steps"].as_f64().map_or("–".to_string(), |v| format!("{v:.0}")),
        f("below_floor_cm"),
        f("jitter_m_s3"),
        f("jitter_root_m_s3"),
        f("jitter_limbs_m_s3"),
        f("speed_m_s"),
        f("lean_deg"),
        f("hand_lift_m"),
        f("foot_lift_m")
    )
}

/// Mean (and for [`WORST`], the largest) of each figure over `rows`; with `spread`, the
/// standard deviation too.
fn summary(rows: &[Value], spread: bool) -> Value {
    let mut out = json!({});
    for key in Kinematics::FIGURES.iter().chain(["bas_aistpp", "bas_bailando"].iter()) {
        let v: Vec<f64> = rows.iter().filter_map(|r| r[*key].as_f64()).collect();
        if v.is_empty() {
            continue;
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        out["mean"][*key] = json!(mean);
        if WORST.contains(key) {
            out["worst"][*key] = json!(v.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        if spread {
            out["std"][*key] = json!((v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt());
        }
    }
    out
}

/// A set of motions: (name, positions) and which file (condition) each came from.
struct Set {
    names: Vec<String>,
    motions: Vec<Vec<f32>>,
    group: Vec<usize>,
}

fn load(paths: &[PathBuf], model: &Model, units: mofusion::io::bvh::Units, min_frames: usize) -> Result<Set, Failure> {
    let sk = &model.config.file.skeleton;
    let joints = sk.names.len();
    let mut s = Set { names: vec![], motions: vec![], group: vec![] };
    for (g, path) in motion_io::expand(paths)?.iter().enumerate() {
        let samples = motion_io::read_samples(path, sk, model.core_config().fps, units)?;
        let k = samples.len();
        for (i, p) in samples.into_iter().enumerate() {
            if p.len() < min_frames * joints * 3 {
                return Err(format!(
                    "{}: {} frames; the metrics need at least {min_frames}",
                    path.display(),
                    p.len() / (joints * 3)
                )
                .into());
            }
            s.names.push(if k > 1 { format!("{}#{i}", path.display()) } else { path.display().to_string() });
            s.motions.push(p);
            s.group.push(g);
        }
    }
    Ok(s)
}

fn music_beats(path: &std::path::Path) -> Result<(Vec<f64>, f64), Failure> {
    let clip = audio::decode_file(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (mel, _) = audio::log_mel(&clip, mofusion_core::audio::MelConfig::MOFUSION)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(beats::music_beats(&mel, mofusion_core::audio::MelConfig::MOFUSION.n_mels))
}

/// Each motion's figures as JSON, and its line of text.
fn per_motion(set: &Set, cx: &Eval, music: Option<&(Vec<f64>, f64)>) -> Vec<(Value, String)> {
    let mut rows = vec![];
    for (name, p) in set.names.iter().zip(&set.motions) {
        let k = kinematics(p, cx.joints, cx.fps, &cx.rig, cx.planted.as_deref());
        let mut j = kin_json(&k);
        j["motion"] = json!(name);
        let mut line = format!("{name}: {}", row(&j));
        if let Some((music, _)) = music {
            let mb = beats::motion_beats(p, cx.joints);
            let frames: Vec<f64> = music.iter().map(|t| t * cx.fps).collect();
            let (f, b) = (beats::bas_fact(&mb, &frames), beats::bas_bailando(&mb, &frames));
            j["bas_aistpp"] = json!(f);
            j["bas_bailando"] = json!(b);
            let _ = write!(line, ", BAS {f:.4} (AIST++) {b:.4} (Bailando)");
        }
        rows.push((j, line));
    }
    rows
}

/// FID_k/FID_g, Diversity and Multimodality of `set` against `r`, features normalised by the
/// reference set.
fn set_metrics(set: &Set, r: &Set, cx: &Eval, roles: &[usize; features::ROLES.len()]) -> Result<Value, Failure> {
    let feats = |s: &Set| -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        (
            s.motions.iter().map(|p| features::kinetic(p, cx.joints, cx.fps)).collect(),
            s.motions.iter().map(|p| features::geometric(p, cx.joints, cx.fps, roles)).collect(),
        )
    };
    let ((gk, gg), (rk, rg)) = (feats(set), feats(r));
    let (bk, bg) = (sets::moments(&rk), sets::moments(&rg));
    let (nk, ng) = (sets::normalise(&gk, &bk), sets::normalise(&gg, &bg));
    let mut s =
        json!({"motions": set.motions.len(), "diversity_k": sets::diversity(&nk), "diversity_g": sets::diversity(&ng)});
    let groups: Vec<Vec<Vec<f64>>> = (0..=set.group.iter().copied().max().unwrap_or(0))
        .map(|g| (0..nk.len()).filter(|&i| set.group[i] == g).map(|i| nk[i].clone()).collect())
        .collect();
    if groups.iter().any(|g| g.len() > 1) {
        s["multimodality_k"] = json!(sets::multimodality(&groups));
    }
    if r.motions.len() < 2 || set.motions.len() < 2 {
        return Err("FID needs at least 2 motions and 2 reference motions".into());
    }
    s["reference_motions"] = json!(r.motions.len());
    s["fid_k"] = json!(sets::fid(&nk, &sets::normalise(&rk, &bk)));
    s["fid_g"] = json!(sets::fid(&ng, &sets::normalise(&rg, &bg)));
    s["reference_diversity_k"] = json!(sets::diversity(&sets::normalise(&rk, &bk)));
    s["reference_diversity_g"] = json!(sets::diversity(&sets::normalise(&rg, &bg)));
    Ok(s)
}

/// What every motion is measured with.
struct Eval<'a> {
    rig: Rig<'a>,
    joints: usize,
    fps: f64,
    planted: Option<Vec<f64>>,
}

pub fn run(a: EvalArgs) -> Result<String, Failure> {
    let model_path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let sk = &model.config.file.skeleton;
    let set = load(&a.motions, &model, a.bvh_units, 4)?;
    let reference = if a.reference.is_empty() { None } else { Some(load(&a.reference, &model, a.bvh_units, 4)?) };
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names).with_rest(&sk.offsets);
    let joints = sk.parents.len();
    let planted = reference.as_ref().map(|r| {
        let motions: Vec<&[f32]> = r.motions.iter().map(|m| m.as_slice()).collect();
        contacts::planted_heights(&motions, joints, &rig.feet)
    });
    let cx = Eval { rig, joints, fps: model.core_config().fps, planted };
    let music = a.music.as_deref().map(music_beats).transpose()?;
    let rows = per_motion(&set, &cx, music.as_ref());
    let figures: Vec<Value> = rows.iter().map(|r| r.0.clone()).collect();
    let mut out = summary(&figures, false);
    out["motions"] = json!(figures);
    if let Some((beats, bpm)) = &music {
        out["music"] = json!({"file": a.music.as_ref().map(|p| p.display().to_string()), "bpm": bpm, "beats_s": beats});
    }
    if let Some(r) = &reference {
        let roles = features::roles(&sk.names)?;
        out["set"] = set_metrics(&set, r, &cx, &roles)?;
        let real: Vec<Value> = per_motion(r, &cx, None).into_iter().map(|r| r.0).collect();
        out["reference"] = summary(&real, true);
    }
    if a.json {
        return Ok(format!("{out}\n"));
    }
    Ok(text(&rows, &out))
}

fn text(rows: &[(Value, String)], out: &Value) -> String {
    let mut text = String::new();
    for r in rows {
        let _ = writeln!(text, "{}", r.1);
    }
    let sum = out;
    if rows.len() > 1 {
        let _ = writeln!(text, "mean of {}: {}", rows.len(), row(&sum["mean"]));
        let w = |k: &str| sum["worst"][k].as_f64().unwrap_or(0.0);
        let _ = writeln!(
            text,
            "worst: bone-length std {:.2} mm, bone-length error {:.2} mm, foot slide {:.2} cm a step, below floor \
             {:.2} cm, jitter {:.1} m/s³",
            w("bone_std_mm"),
            w("bone_error_worst_mm"),
            w("foot_slide_worst_cm"),
            w("below_floor_cm"),
            w("jitter_m_s3")
        );
    }
    if let Some(m) = out.get("music") {
        let _ = writeln!(
            text,
            "music: {:.1} BPM, {} beats",
            m["bpm"].as_f64().unwrap_or(0.0),
            m["beats_s"].as_array().map_or(0, |b| b.len())
        );
    }
    if let Some(r) = out.get("reference") {
        let _ = writeln!(text, "reference mean: {}", row(&r["mean"]));
        let _ = writeln!(text, "reference std:  {}", row(&r["std"]));
    }
    if let Some(s) = out.get("set") {
        let _ = writeln!(text, "{}", set_line(s));
    }
    text
}

fn set_line(s: &Value) -> String {
    let f = |k: &str| s.get(k).and_then(Value::as_f64);
    let mut line = format!(
        "set of {}: Diversity_k {:.3}, Diversity_g {:.3}",
        s["motions"],
        f("diversity_k").unwrap_or(0.0),
        f("diversity_g").unwrap_or(0.0)
    );
    if let Some(m) = f("multimodality_k") {
        let _ = write!(line, ", Multimodality_k {m:.3}");
    }
    if let (Some(k), Some(g)) = (f("fid_k"), f("fid_g")) {
        let _ = write!(
            line,
            "; against {} reference motions: FID_k {k:.3}, FID_g {g:.3} (reference Diversity_k {:.3}, Diversity_g {:.3})",
            s["reference_motions"],
            f("reference_diversity_k").unwrap_or(0.0),
            f("reference_diversity_g").unwrap_or(0.0)
        );
    }
    line
}
