//! `mofusion eval`: per motion, kinematic plausibility; against music, both Beat Alignment
//! Scores; against a reference set, FID_k/FID_g, Diversity and Multimodality
//! (`runtime/src/eval/`).

use super::Failure;
use clap::Args;
use mofusion::eval::{beats, features, kinematics, sets, Kinematics, Rig};
use mofusion::{audio, motion_io, Model};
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
    /// Multimodality (features normalised by the reference's mean and deviation).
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
    bvh_units: mofusion::bvh::Units,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn row(k: &Kinematics) -> String {
    format!(
        "bone-length std {:.2} mm, left/right asymmetry {:.2} mm, foot skating {:.3} m/s, jitter {:.1} m/s³",
        k.bone_std_mm, k.asymmetry_mm, k.foot_skating_m_s, k.jitter_m_s3
    )
}

fn kin_json(k: &Kinematics) -> Value {
    json!({"bone_std_mm": k.bone_std_mm, "asymmetry_mm": k.asymmetry_mm,
           "foot_skating_m_s": k.foot_skating_m_s, "jitter_m_s3": k.jitter_m_s3})
}

/// A set of motions: (name, positions) and which file (condition) each came from.
struct Set {
    names: Vec<String>,
    motions: Vec<Vec<f32>>,
    group: Vec<usize>,
}

fn load(paths: &[PathBuf], model: &Model, units: mofusion::bvh::Units, min_frames: usize) -> Result<Set, Failure> {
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

pub fn run(a: EvalArgs) -> Result<String, Failure> {
    let model_path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let sk = &model.config.file.skeleton;
    let fps = model.core_config().fps;
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names);
    let joints = sk.parents.len();
    let set = load(&a.motions, &model, a.bvh_units, 4)?;
    let music = match &a.music {
        None => None,
        Some(p) => {
            let clip = audio::decode_file(p).map_err(|e| format!("{}: {e}", p.display()))?;
            let (mel, _) = audio::log_mel(&clip, mofusion_core::audio::MelConfig::MOFUSION)
                .map_err(|e| format!("{}: {e}", p.display()))?;
            Some(beats::music_beats(&mel, mofusion_core::audio::MelConfig::MOFUSION.n_mels))
        }
    };
    let mut rows = vec![];
    for (name, p) in set.names.iter().zip(&set.motions) {
        let k = kinematics(p, joints, fps, &rig);
        let mut j = kin_json(&k);
        j["motion"] = json!(name);
        let mut line = format!("{name}: {}", row(&k));
        if let Some((music, _)) = &music {
            let mb = beats::motion_beats(p, joints);
            let frames: Vec<f64> = music.iter().map(|t| t * fps).collect();
            let (f, b) = (beats::bas_fact(&mb, &frames), beats::bas_bailando(&mb, &frames));
            j["bas_aistpp"] = json!(f);
            j["bas_bailando"] = json!(b);
            let _ = write!(line, ", BAS {f:.4} (AIST++) {b:.4} (Bailando)");
        }
        rows.push((k, j, line));
    }
    let n = rows.len() as f64;
    let mean_of = |key: &str| rows.iter().filter_map(|r| r.1[key].as_f64()).sum::<f64>() / n;
    let mut mean = json!({});
    for key in ["bone_std_mm", "asymmetry_mm", "foot_skating_m_s", "jitter_m_s3", "bas_aistpp", "bas_bailando"] {
        if rows[0].1.get(key).is_some() {
            mean[key] = json!(mean_of(key));
        }
    }
    let mut out = json!({"motions": rows.iter().map(|r| r.1.clone()).collect::<Vec<_>>(), "mean": mean});
    if let Some((music, bpm)) = &music {
        out["music"] = json!({"file": a.music.as_ref().map(|p| p.display().to_string()), "bpm": bpm, "beats_s": music});
    }
    // set metrics: features normalised by the reference set (or by the motions themselves)
    let roles = features::roles(&sk.names)?;
    let feats = |s: &Set| -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        (
            s.motions.iter().map(|p| features::kinetic(p, joints, fps)).collect(),
            s.motions.iter().map(|p| features::geometric(p, joints, fps, &roles)).collect(),
        )
    };
    let reference = if a.reference.is_empty() { None } else { Some(load(&a.reference, &model, a.bvh_units, 4)?) };
    let (gk, gg) = if reference.is_some() { feats(&set) } else { (vec![], vec![]) };
    if let Some(r) = &reference {
        let (rk, rg) = feats(r);
        let (bk, bg) = (sets::moments(&rk), sets::moments(&rg));
        let (nk, ng) = (sets::normalise(&gk, &bk), sets::normalise(&gg, &bg));
        let mut s = json!({"motions": set.motions.len(), "diversity_k": sets::diversity(&nk), "diversity_g": sets::diversity(&ng)});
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
        out["set"] = s;
    }
    if a.json {
        return Ok(format!("{out}\n"));
    }
    let mut text = String::new();
    for r in &rows {
        let _ = writeln!(text, "{}", r.2);
    }
    if rows.len() > 1 {
        let m = Kinematics {
            bone_std_mm: mean_of("bone_std_mm"),
            asymmetry_mm: mean_of("asymmetry_mm"),
            foot_skating_m_s: mean_of("foot_skating_m_s"),
            jitter_m_s3: mean_of("jitter_m_s3"),
        };
        let _ = writeln!(text, "mean of {}: {}", rows.len(), row(&m));
    }
    if let Some((music, bpm)) = &music {
        let _ = writeln!(text, "music: {bpm:.1} BPM, {} beats", music.len());
    }
    if let Some(s) = out.get("set") {
        let f = |k: &str| s.get(k).and_then(Value::as_f64);
        let mut line = format!(
            "set of {}: Diversity_k {:.3}, Diversity_g {:.3}",
            set.motions.len(),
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
        let _ = writeln!(text, "{line}");
    }
    Ok(text)
}
