//! Writing a generated motion by the output's extension: `.npy` (float32 [frames, joints, 3]),
//! `.json` (`{"fps", "frames", "joints", "names", "positions": [[[x, y, z], …], …]}`) or `.csv`
//! (`frame,joint,x,y,z` a row), metres, y up; always atomically.

use crate::fsutil::write_atomic;
use crate::generate::Motion;
use std::fmt::Write;
use std::path::Path;

/// The formats `write` knows, by extension.
pub const EXTENSIONS: [&str; 3] = ["npy", "json", "csv"];

/// Refuse an output path before any work: an unknown extension or a missing folder.
pub fn check_output(path: &Path) -> Result<(), String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !EXTENSIONS.contains(&ext.as_str()) {
        return Err(format!("{}: the output must end in .{}", path.display(), EXTENSIONS.join(", .")));
    }
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
            Err(format!("{}: the folder {} does not exist", path.display(), dir.display()))
        }
        _ => Ok(()),
    }
}

/// Write `m` to `path` in the format its extension names; `names` are the joints'.
pub fn write(path: &Path, m: &Motion, names: &[String]) -> Result<(), String> {
    check_output(path)?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let bytes = match ext.as_str() {
        "npy" => crate::npy::encode(&[m.frames, m.joints, 3], &m.positions),
        "json" => {
            let frames: Vec<Vec<[f32; 3]>> =
                (0..m.frames).map(|f| (0..m.joints).map(|j| m.at(f, j)).collect()).collect();
            let v = serde_json::json!({
                "fps": m.fps, "frames": m.frames, "joints": m.joints, "names": names, "positions": frames,
            });
            v.to_string().into_bytes()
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
    write_atomic(path, &bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}
