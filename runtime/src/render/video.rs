//! `mofusion render -o motion.mp4`: the GIF's frames, every one, piped as raw RGB to `ffmpeg`
//! (H.264, yuv420p) when it is on the PATH; written beside the output and renamed into place.

use crate::render::gif::Renderer;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `ffmpeg` on the PATH, if any.
pub fn ffmpeg() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("ffmpeg")).find(|p| p.is_file())
}

/// Encode `r` at `fps` to `out` with `ffmpeg`.
pub fn mp4(r: &Renderer, fps: f64, out: &Path) -> Result<(), String> {
    let exe = ffmpeg().ok_or("an .mp4 needs ffmpeg on the PATH, and there is none (write .gif or .html instead)")?;
    let (w, h) = r.size();
    // H.264 in yuv420p needs even sizes
    if w % 2 == 1 || h % 2 == 1 {
        return Err(format!("an .mp4 needs an even --size ({w} is odd)"));
    }
    let name = out.file_name().and_then(|n| n.to_str()).unwrap_or("out.mp4");
    let tmp = out.with_file_name(format!(".{name}.tmp-{}.mp4", std::process::id()));
    let mut child = Command::new(exe)
        .args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &format!("{w}x{h}")])
        .args(["-r", &format!("{fps}"), "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart"])
        .arg(&tmp)
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot run ffmpeg: {e}"))?;
    let mut fed = Ok(());
    if let Some(mut stdin) = child.stdin.take() {
        for f in 0..r.frames() {
            if let Err(e) = stdin.write_all(&r.rgb(f)) {
                fed = Err(format!("ffmpeg stopped reading: {e}"));
                break;
            }
        }
    }
    let done = child.wait_with_output().map_err(|e| format!("ffmpeg: {e}"))?;
    let result = if !done.status.success() {
        Err(format!("ffmpeg failed: {}", String::from_utf8_lossy(&done.stderr).trim()))
    } else {
        fed.and_then(|_| std::fs::rename(&tmp, out).map_err(|e| format!("cannot write {}: {e}", out.display())))
    };
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
