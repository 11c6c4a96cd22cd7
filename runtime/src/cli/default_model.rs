//! Where `mofusion generate` finds a model when none is named: the shipped default model of
//! `models/` (`models/README.md` is its card).

use std::path::{Path, PathBuf};

/// The default model's file name inside `models/`.
pub const DEFAULT_MODEL: &str = "bandai-text-int8.safetensors";

/// `$MOFUSION_MODELS/DEFAULT_MODEL`, else `./models/DEFAULT_MODEL`, else `models/` of the
/// checkout the binary was built in (`target/release/mofusion` → `models/`).
pub fn find() -> Result<PathBuf, String> {
    let mut tried = Vec::new();
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Ok(d) = std::env::var("MOFUSION_MODELS") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("models"));
    if let Some(root) =
        std::env::current_exe().ok().as_deref().and_then(Path::parent).and_then(Path::parent).and_then(Path::parent)
    {
        dirs.push(root.join("models"));
    }
    for d in dirs {
        let p = d.join(DEFAULT_MODEL);
        if p.is_file() {
            return Ok(p);
        }
        tried.push(p.display().to_string());
    }
    Err(format!(
        "no model given and no default model found (looked for {}); name a model file, or set MOFUSION_MODELS to the folder that holds {DEFAULT_MODEL}",
        tried.join(", ")
    ))
}
