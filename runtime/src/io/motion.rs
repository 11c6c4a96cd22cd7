//! Motion files by extension. Written: `.npy` (float32 [frames, joints, 3]), `.json`
//! (`{"fps", "frames", "joints", "names", "positions": [[[x, y, z], …], …]}`), `.csv`
//! (`frame,joint,x,y,z` a row) and `.bvh` (the skeleton's rest offsets, rotations solved from
//! the positions: [`crate::io::bvh::solve`]); metres, y up; always atomically. Read: `.npy` and
//! `.bvh` (forward kinematics, cm or m, resampled to the model's frame rate).

use crate::generate::Motion;
use crate::io::atomic::write_atomic;
use crate::io::bvh::{self, Units};
use crate::model::config::Skeleton;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The formats `write` knows, by extension.
pub const EXTENSIONS: [&str; 4] = ["npy", "json", "csv", "bvh"];

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Refuse an output path before any work: an unknown extension or a missing folder.
pub fn check_output(path: &Path) -> Result<(), String> {
    if !EXTENSIONS.contains(&extension(path).as_str()) {
        return Err(format!("{}: the output must end in .{}", path.display(), EXTENSIONS.join(", .")));
    }
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
            Err(format!("{}: the folder {} does not exist", path.display(), dir.display()))
        }
        _ => Ok(()),
    }
}

/// How `.bvh` outputs are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BvhOptions {
    /// Position channels on every joint, so the file gives back the positions exactly (else
    /// only the root's, and the bones keep their rest lengths).
    pub translations: bool,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions { translations: true }
    }
}

/// Write `m` to `path` in the format its extension names, on `skeleton`. Returns warnings
/// (a `.bvh` for a skeleton without rest offsets).
pub fn write(path: &Path, m: &Motion, skeleton: &Skeleton, opts: BvhOptions) -> Result<Vec<String>, String> {
    check_output(path)?;
    let names = &skeleton.names;
    let mut warnings = vec![];
    let bytes = match extension(path).as_str() {
        "npy" => crate::io::npy::encode(&[m.frames, m.joints, 3], &m.positions),
        "json" => {
            let frames: Vec<Vec<[f32; 3]>> =
                (0..m.frames).map(|f| (0..m.joints).map(|j| m.at(f, j)).collect()).collect();
            let mut v = serde_json::json!({
                "fps": m.fps, "frames": m.frames, "joints": m.joints, "names": names, "positions": frames,
            });
            if !m.contact_joints.is_empty() {
                let k = m.contact_joints.len();
                v["contact_joints"] =
                    m.contact_joints.iter().map(|&j| names.get(j).cloned().unwrap_or_default()).collect();
                v["contacts"] = m.contacts.chunks(k).map(|c| c.to_vec()).collect();
            }
            v.to_string().into_bytes()
        }
        "bvh" => {
            let p: Vec<f64> = m.positions.iter().map(|&v| v as f64).collect();
            let offsets = if skeleton.offsets.len() == m.joints {
                skeleton.offsets.clone()
            } else {
                warnings.push(format!(
                    "{}: the model's skeleton has no rest offsets; the BVH's are the motion's mean bone lengths",
                    path.display()
                ));
                bvh::solve::offsets_from(&p, &skeleton.parents)
            };
            let solved = bvh::solve(&p, names, &skeleton.parents, &offsets, m.fps, opts.translations);
            if !opts.translations {
                warnings.push(format!(
                    "{}: rest bone lengths kept; joints are up to {:.1} mm from the generated positions",
                    path.display(),
                    solved.max_error_m * 1000.0
                ));
            }
            bvh::to_text(&solved.bvh).into_bytes()
        }
        _ => {
            let mut s = String::from("frame,joint,x,y,z\n");
            for f in 0..m.frames {
                for j in 0..m.joints {
                    let p = m.at(f, j);
                    let _ = writeln!(s, "{f},{},{},{},{}", names.get(j).map_or("", String::as_str), p[0], p[1], p[2]);
                }
            }
            s.into_bytes()
        }
    };
    // the contacts first: a failed motion write then leaves no motion beside stale contacts
    if !m.contact_joints.is_empty() {
        let side = contacts_path(path);
        let c = crate::io::npy::encode(&[m.frames, m.contact_joints.len()], &m.contacts);
        write_atomic(&side, &c).map_err(|e| format!("cannot write {}: {e}", side.display()))?;
    }
    write_atomic(path, &bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(warnings)
}

/// Where the contacts of a motion written to `path` go: `NAME.contacts.npy` beside it
/// (float32 `[frames, contact joints]`, the model's contact channels: above 0.5 planted).
pub fn contacts_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map_or_else(|| "motion".into(), |s| s.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}.contacts.npy"))
}

/// Linear interpolation in time, `[frames, J, 3]` at `fps_in` → at `fps_out` (as
/// `mofusion_ref.data.resample`).
pub fn resample(p: &[f64], joints: usize, fps_in: f64, fps_out: f64) -> Vec<f64> {
    let w = joints * 3;
    let n = p.len() / w;
    if (fps_in - fps_out).abs() < 1e-3 * fps_out || n == 0 {
        return p.to_vec();
    }
    let m = ((n - 1) as f64 / fps_in * fps_out + 1e-9).floor() as usize + 1;
    let mut out = Vec::with_capacity(m * w);
    for k in 0..m {
        let t = k as f64 * fps_in / fps_out;
        let i0 = (t.floor() as usize).min(n - 1);
        let i1 = (i0 + 1).min(n - 1);
        let a = t - i0 as f64;
        out.extend((0..w).map(|c| p[i0 * w + c] * (1.0 - a) + p[i1 * w + c] * a));
    }
    out
}

/// The motions of a file: one, or K from a `.npy` of `[K, frames, joints, 3]` (what
/// `generate --samples K` writes: K samples of one condition).
pub fn read_samples(path: &Path, skeleton: &Skeleton, fps: f64, units: Units) -> Result<Vec<Vec<f32>>, String> {
    if extension(path) == "npy" {
        let (shape, p) = crate::io::npy::read(path).map_err(|e| e.to_string())?;
        let joints = skeleton.names.len();
        if shape.len() == 4 && shape[0] > 0 && shape[1] > 0 && shape[2] == joints && shape[3] == 3 {
            if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                return Err(format!("{}: NaN or infinity at value {i}", path.display()));
            }
            let n = shape[1] * joints * 3;
            return Ok(p.chunks_exact(n).map(<[f32]>::to_vec).collect());
        }
    }
    Ok(vec![read(path, skeleton, fps, units)?])
}

/// The motion files (`.npy`, `.bvh`) of `paths`, a folder standing for the files in it
/// (sorted by name; the contacts `generate` writes beside a motion, `NAME.contacts.npy`, are
/// not motions and are left out).
pub fn expand(paths: &[std::path::PathBuf]) -> Result<Vec<std::path::PathBuf>, String> {
    let mut out = vec![];
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<_> = std::fs::read_dir(p)
                .map_err(|e| format!("{}: {e}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| matches!(extension(f).as_str(), "npy" | "bvh"))
                .filter(|f| !f.file_name().is_some_and(|n| n.to_string_lossy().ends_with(".contacts.npy")))
                .collect();
            if files.is_empty() {
                return Err(format!("{}: no .npy or .bvh motions in the folder", p.display()));
            }
            files.sort();
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// A motion for a model: `[frames, joints, 3]` float32 metres at `fps`, from `.npy` (as
/// `generate` writes it) or `.bvh` (the skeleton's joints picked by name; `units` for its
/// lengths). The error names the file and the problem.
pub fn read(path: &Path, skeleton: &Skeleton, fps: f64, units: Units) -> Result<Vec<f32>, String> {
    let joints = skeleton.names.len();
    let p = match extension(path).as_str() {
        "npy" => {
            let (shape, p) = crate::io::npy::read(path).map_err(|e| e.to_string())?;
            if shape.len() != 3 || shape[1] != joints || shape[2] != 3 || shape[0] == 0 {
                return Err(format!(
                    "{}: shape {shape:?}, expected [frames, {joints}, 3] for the model's skeleton",
                    path.display()
                ));
            }
            p
        }
        "bvh" => {
            let bytes = crate::read::read_capped(path, crate::read::MAX_NPY_BYTES)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            let text = String::from_utf8(bytes)
                .map_err(|_| format!("{}: a BVH is text; this is not UTF-8", path.display()))?;
            let b = bvh::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
            if b.frames == 0 {
                return Err(format!("{}: the BVH has no frames", path.display()));
            }
            let all = bvh::positions(&b);
            let scale = bvh::to_metres(units, &all, &b.parents);
            let picked = bvh::select(&b, &all, &skeleton.names).map_err(|e| format!("{}: {e}", path.display()))?;
            let metres: Vec<f64> = picked.iter().map(|v| v * scale).collect();
            resample(&metres, joints, b.fps(), fps).iter().map(|&v| v as f32).collect()
        }
        other => return Err(format!("{}: cannot read .{other} motions (.npy or .bvh)", path.display())),
    };
    if let Some(i) = p.iter().position(|v| !v.is_finite()) {
        return Err(format!("{}: NaN or infinity at value {i}", path.display()));
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_folder_stands_for_its_motions_not_their_contacts() {
        let dir = std::env::temp_dir().join(format!("mofusion-expand-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["b.npy", "b.contacts.npy", "a.bvh", "notes.txt"] {
            std::fs::write(dir.join(f), b"").unwrap();
        }
        let files = super::expand(std::slice::from_ref(&dir)).unwrap();
        let names: Vec<_> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["a.bvh", "b.npy"]);
        // named, a contacts file is read as what it is (and refused by the reader)
        assert_eq!(super::expand(&[dir.join("b.contacts.npy")]).unwrap().len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
