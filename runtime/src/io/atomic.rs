//! Writing output files so that a failure leaves nothing half-written, and an output that is
//! not a regular file is never replaced by one.

use std::io::Write;
use std::path::Path;

/// Write `bytes` to `path` atomically: a temporary file beside it, flushed to disk, then
/// renamed over it. On any error the temporary file is removed and `path` is untouched.
///
/// What `path` already is decides how: a symbolic link is followed (its target is replaced
/// atomically, the link stays); a character or block device (`/dev/null`, a terminal) is
/// written in place; a FIFO, a socket or a directory is refused. Renaming over any of those
/// would replace it with a regular file (as root, `-o /dev/null` would replace `/dev/null`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        let kind = meta.file_type();
        if kind.is_symlink() {
            let target = std::fs::canonicalize(path).map_err(|e| {
                std::io::Error::new(e.kind(), format!("{} is a symbolic link that leads nowhere ({e})", path.display()))
            })?;
            return write_atomic(&target, bytes);
        }
        if kind.is_dir() {
            return Err(std::io::Error::other(format!("{} is a directory", path.display())));
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if kind.is_char_device() || kind.is_block_device() {
                let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
                return f.write_all(bytes);
            }
            if kind.is_fifo() || kind.is_socket() {
                return Err(std::io::Error::other(format!(
                    "{} is a FIFO or socket: give a file name (or a device such as /dev/stdout)",
                    path.display()
                )));
            }
        }
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    remove_stale_temporaries(path, name);
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    match result.and_then(|_| std::fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// The temporary files of earlier writes to `path` (`.NAME.tmp-PID`) whose process is gone
/// (killed mid-write: nothing else removes them). Linux only (`/proc/PID` tells whether the
/// process lives); elsewhere they stay.
fn remove_stale_temporaries(path: &Path, name: &str) {
    let proc_fs = Path::new("/proc/self");
    if !proc_fs.exists() {
        return;
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else { continue };
        if pid.parse::<u32>().is_ok_and(|p| p != std::process::id() && !Path::new("/proc").join(pid).exists()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::unix::fs::FileTypeExt;

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("mofusion-fsutil-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_symlink_is_followed_and_kept() {
        let d = dir("link");
        let (target, link) = (d.join("target.npy"), d.join("link.npy"));
        std::fs::write(&target, b"old").unwrap();
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link was replaced");
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        // a dangling link is an error naming it, and creates nothing
        let dangling = d.join("dangling.npy");
        std::os::unix::fs::symlink(d.join("nowhere/x"), &dangling).unwrap();
        let e = write_atomic(&dangling, b"x").unwrap_err();
        assert!(e.to_string().contains("leads nowhere"), "{e}");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 3);
    }

    #[test]
    fn devices_are_written_in_place_and_fifos_and_directories_refused() {
        write_atomic(Path::new("/dev/null"), b"discarded").unwrap();
        assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device());
        let d = dir("special");
        let e = write_atomic(&d, b"x").unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        let fifo = d.join("pipe");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
        if made {
            let e = write_atomic(&fifo, b"x").unwrap_err();
            assert!(e.to_string().contains("FIFO"), "{e}");
            assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo(), "the FIFO was replaced");
        }
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), made as usize, "a temporary file was left");
    }
}
