//! `mofusion eval`: the kinematic plausibility of motions (`runtime/src/eval.rs`).

use clap::Args;
use mofusion_runtime::eval::{kinematics, Kinematics, Rig};
use mofusion_runtime::{motion_io, Model};
use std::fmt::Write;
use std::path::PathBuf;

/// Example: `mofusion eval walk.npy run.npy --json`.
#[derive(Args, Debug)]
#[command(after_help = "Example: mofusion eval walk.npy run.npy --json")]
pub struct EvalArgs {
    /// Motions: float32 `.npy` [frames, joints, 3], metres, y up, or `.bvh` files with the
    /// model's joint names.
    #[arg(required = true)]
    motions: Vec<PathBuf>,
    /// Units of BVH motions: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion_runtime::bvh::Units,
    /// The model whose skeleton and frame rate the motions have (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Print JSON (one object per motion, and their mean).
    #[arg(long)]
    json: bool,
}

fn row(k: &Kinematics) -> String {
    format!(
        "bone-length std {:.2} mm, left/right asymmetry {:.2} mm, foot skating {:.3} m/s, jitter {:.1} m/s³",
        k.bone_std_mm, k.asymmetry_mm, k.foot_skating_m_s, k.jitter_m_s3
    )
}

fn json(name: &str, k: &Kinematics) -> String {
    format!(
        "{{\"motion\": {}, \"bone_std_mm\": {}, \"asymmetry_mm\": {}, \"foot_skating_m_s\": {}, \"jitter_m_s3\": {}}}",
        serde_json::Value::String(name.to_string()),
        k.bone_std_mm,
        k.asymmetry_mm,
        k.foot_skating_m_s,
        k.jitter_m_s3
    )
}

pub fn run(a: EvalArgs) -> Result<String, String> {
    let model_path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let sk = &model.config.file.skeleton;
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names);
    let joints = sk.parents.len();
    let mut rows = Vec::new();
    for path in &a.motions {
        let p = motion_io::read(path, sk, model.core_config().fps, a.bvh_units)?;
        if p.len() < 2 * joints * 3 {
            return Err(format!("{}: one frame; the metrics need at least 2", path.display()));
        }
        rows.push((path.display().to_string(), kinematics(&p, joints, model.core_config().fps, &rig)));
    }
    let n = rows.len() as f64;
    let mean = Kinematics {
        bone_std_mm: rows.iter().map(|r| r.1.bone_std_mm).sum::<f64>() / n,
        asymmetry_mm: rows.iter().map(|r| r.1.asymmetry_mm).sum::<f64>() / n,
        foot_skating_m_s: rows.iter().map(|r| r.1.foot_skating_m_s).sum::<f64>() / n,
        jitter_m_s3: rows.iter().map(|r| r.1.jitter_m_s3).sum::<f64>() / n,
    };
    let mut s = String::new();
    if a.json {
        let items: Vec<String> = rows.iter().map(|(n, k)| json(n, k)).collect();
        let _ = writeln!(s, "{{\"motions\": [{}], \"mean\": {}}}", items.join(", "), json("mean", &mean));
    } else {
        for (name, k) in &rows {
            let _ = writeln!(s, "{name}: {}", row(k));
        }
        if rows.len() > 1 {
            let _ = writeln!(s, "mean of {}: {}", rows.len(), row(&mean));
        }
    }
    Ok(s)
}
