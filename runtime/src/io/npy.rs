//! Float32 `.npy` files (NumPy's format, version 1.0, C order, little-endian): the motion
//! output `[frames, joints, 3]` and conditioning inputs `[tokens, features]`.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub enum NpyError {
    /// The file cannot be read or written.
    Io { path: PathBuf, reason: String },
    /// The bytes are not a float32 C-order `.npy` (the reason says what is wrong).
    Format { reason: String },
}

impl fmt::Display for NpyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NpyError::Io { path, reason } => write!(f, "{}: {reason}", path.display()),
            NpyError::Format { reason } => write!(f, "{reason}"),
        }
    }
}

impl std::error::Error for NpyError {}

impl NpyError {
    /// The format error, with the file it came from.
    fn in_file(self, path: &Path) -> NpyError {
        match self {
            NpyError::Format { reason } => NpyError::Io { path: path.to_path_buf(), reason },
            other => other,
        }
    }
}

fn bad<T>(reason: impl Into<String>) -> Result<T, NpyError> {
    Err(NpyError::Format { reason: reason.into() })
}

/// Encode `values` with `shape` as `.npy` bytes.
pub fn encode(shape: &[usize], values: &[f32]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if shape.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_text}, }}");
    // magic (6) + version (2) + length (2) + header + '\n', padded to a multiple of 64
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.div_ceil(64) * 64 - unpadded));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 4 * values.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Write atomically (`fsutil::write_atomic`): a failure leaves no half-written file.
pub fn write(path: &Path, shape: &[usize], values: &[f32]) -> Result<(), NpyError> {
    crate::io::atomic::write_atomic(path, &encode(shape, values))
        .map_err(|e| NpyError::Io { path: path.to_path_buf(), reason: format!("cannot write: {e}") })
}

/// Decode a float32 C-order `.npy`; the error says what is wrong with the bytes.
pub fn decode(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f32>), NpyError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return bad("not a .npy file (no \\x93NUMPY magic)");
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return bad(format!(".npy version {v} is not supported")),
    };
    let Some(header) = bytes.get(start..start + header_len) else { return bad("the .npy header is cut short") };
    let Ok(header) = std::str::from_utf8(header) else { return bad("the .npy header is not text") };
    let field = |key: &str| -> Option<&str> {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let Some(descr) = field("descr") else { return bad("the .npy header has no descr") };
    if !(descr.starts_with("'<f4'") || descr.starts_with("'f4'")) {
        return bad(format!("dtype {} is not little-endian float32 ('<f4')", descr.split(',').next().unwrap_or("?")));
    }
    if field("fortran_order").is_some_and(|v| v.starts_with("True")) {
        return bad("Fortran-order arrays are not supported");
    }
    let Some(shape_text) = field("shape") else { return bad("the .npy header has no shape") };
    let Some(inner) = shape_text.strip_prefix('(').and_then(|s| s.split(')').next()) else {
        return bad("the .npy shape is not a tuple");
    };
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| NpyError::Format { reason: format!("shape entry `{s}` is not a number") }))
        .collect::<Result<_, _>>()?;
    // the byte count must not wrap: [2^62, 1] would pass a wrapped check and panic later
    let Some(bytes_needed) = shape.iter().try_fold(4usize, |a, &d| a.checked_mul(d)) else {
        return bad(format!("the .npy shape {shape:?} overflows"));
    };
    let data = &bytes[start + header_len..];
    if data.len() != bytes_needed {
        let why = if data.len() < bytes_needed { "truncated" } else { "extra bytes after the data" };
        return bad(format!("shape {shape:?} needs {bytes_needed} data bytes, the file has {} ({why})", data.len()));
    }
    let values = data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    Ok((shape, values))
}

/// Read a float32 `.npy` file.
pub fn read(path: &Path) -> Result<(Vec<usize>, Vec<f32>), NpyError> {
    let bytes = crate::read::read_capped(path, crate::read::MAX_NPY_BYTES)
        .map_err(|e| NpyError::Io { path: path.to_path_buf(), reason: format!("cannot read: {e}") })?;
    decode(&bytes).map_err(|e| e.in_file(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    // np.save(f, np.arange(6, dtype='<f4').reshape(2, 3)) writes this 128-byte file:
    // magic, version 1.0, header length 118, the dict padded to 127 bytes with spaces and '\n'.
    #[test]
    fn encodes_what_numpy_writes_and_reads_it_back() {
        let bytes = encode(&[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(bytes.len(), 128 + 24);
        assert_eq!(&bytes[..10], b"\x93NUMPY\x01\x00\x76\x00");
        assert!(bytes[10..128].starts_with(b"{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert_eq!(bytes[127], b'\n');
        assert_eq!(decode(&bytes).unwrap(), (vec![2, 3], vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]));
        assert_eq!(decode(&encode(&[4], &[1.0; 4])).unwrap().0, vec![4]);
    }

    #[test]
    fn a_file_too_short_or_too_long_for_its_shape_says_which() {
        let mut bytes = encode(&[2, 3], &[0.0; 6]);
        bytes.extend_from_slice(&[0; 4]);
        assert!(decode(&bytes).unwrap_err().to_string().ends_with("the file has 28 (extra bytes after the data)"));
        bytes.truncate(bytes.len() - 8);
        assert!(decode(&bytes).unwrap_err().to_string().ends_with("the file has 20 (truncated)"));
    }

    #[test]
    fn bad_files_say_why() {
        let bytes = encode(&[2, 3], &[0.0; 6]);
        assert!(decode(&bytes[..bytes.len() - 4]).unwrap_err().to_string().contains("truncated"));
        assert!(decode(b"hello world").unwrap_err().to_string().contains("magic"));
        let mut f8 = bytes.clone();
        let at = f8.windows(3).position(|w| w == b"<f4").unwrap();
        f8[at + 2] = b'8';
        assert!(decode(&f8).unwrap_err().to_string().contains("float32"));
        // a shape whose byte count wraps is refused, not read
        // (the header keeps its length: the longer shape takes 20 of the padding spaces)
        let empty = encode(&[0], &[]);
        let header = String::from_utf8(empty[10..].to_vec()).unwrap();
        let header = header.replace(&format!("(0,), }}{}", " ".repeat(20)), "(4611686018427387904, 1), }");
        let huge = [&empty[..10], header.as_bytes()].concat();
        assert_eq!(huge.len(), empty.len());
        assert!(decode(&huge).unwrap_err().to_string().contains("overflows"), "{header}");
    }
}
