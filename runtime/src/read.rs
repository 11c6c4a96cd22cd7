//! Reading a whole input file with its size known before any byte is read: only regular files
//! (a device or a pipe has no size to trust: `/dev/zero` never ends, `/dev/urandom` never
//! stops), at most a stated cap, and never more bytes than the file said it had.

use std::io::Read;
use std::path::Path;

/// The largest model or text-encoder file read (the `paper` model in f32 is 0.5 GB).
pub const MAX_MODEL_BYTES: u64 = 8 << 30;

/// The largest audio file read (an hour of 48 kHz stereo 24-bit PCM is 1 GB).
pub const MAX_AUDIO_BYTES: u64 = 1 << 30;
/// The largest `.npy` read (a million frames of 21 joints in float32 is 0.25 GB).
pub const MAX_NPY_BYTES: u64 = 2 << 30;

/// `path`'s bytes, refusing what is not a regular file or is larger than `cap`.
pub fn read_capped(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    // the path first: opening a FIFO waits for a writer, forever if none comes
    let regular = |m: &std::fs::Metadata| m.is_file();
    if !regular(&std::fs::metadata(path)?) {
        return Err(not_regular());
    }
    let mut open = std::fs::OpenOptions::new();
    open.read(true);
    // O_NONBLOCK, should the path become a FIFO between the check and the open (no effect on
    // a regular file)
    #[cfg(target_os = "linux")]
    std::os::unix::fs::OpenOptionsExt::custom_flags(&mut open, 0o4000);
    let file = open.open(path)?;
    let meta = file.metadata()?;
    if !regular(&meta) {
        return Err(not_regular());
    }
    if meta.len() > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} bytes, above the {} byte limit", meta.len(), cap),
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // a file that grows while it is read is cut at the length it had
    file.take(meta.len()).read_to_end(&mut bytes)?;
    Ok(bytes)
}

fn not_regular() -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        "not a regular file (devices, pipes and folders are refused: their length is unknown)",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_and_oversized_files_are_refused_before_reading() {
        let e = read_capped(Path::new("/dev/zero"), MAX_MODEL_BYTES).unwrap_err();
        assert!(e.to_string().starts_with("not a regular file"), "{e}");
        let e = read_capped(Path::new("/"), MAX_MODEL_BYTES).unwrap_err();
        assert!(e.to_string().starts_with("not a regular file"), "{e}");
        let path = std::env::temp_dir().join(format!("mofusion-read-{}", std::process::id()));
        std::fs::write(&path, [7u8; 100]).unwrap();
        assert_eq!(read_capped(&path, 100).unwrap(), [7u8; 100]);
        assert_eq!(read_capped(&path, 99).unwrap_err().to_string(), "100 bytes, above the 99 byte limit");
        std::fs::remove_file(&path).unwrap();
    }
}
