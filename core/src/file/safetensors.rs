//! A safetensors file read in place: the header's tensor table over the file's bytes, each
//! tensor a typed view into them (no copy, no allocation). Views need the tensor's bytes to
//! be aligned to its element (`mofusion-export convert` writes files where they always are);
//! a misaligned one is an error naming it.

use super::json::{JsonError, Str, Value};
use crate::error::{name, shape, Error};
use half::f16;

/// The largest header accepted (bytes): far above any model's, far below a memory problem.
pub const MAX_HEADER: usize = 100 << 20;
/// The most dimensions a tensor may have here.
pub const MAX_DIMS: usize = 8;

/// A tensor's stored type: the three a model holds, or another safetensors type (its name
/// and element size), which the header may list but no weight view accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    F32,
    F16,
    I8,
    Other { name: &'static str, size: usize },
}

/// The other types of the safetensors format, with their element sizes.
const OTHER_DTYPES: [(&str, usize); 12] = [
    ("BF16", 2),
    ("F64", 8),
    ("I64", 8),
    ("I32", 4),
    ("I16", 2),
    ("U8", 1),
    ("U16", 2),
    ("U32", 4),
    ("U64", 8),
    ("BOOL", 1),
    ("F8_E4M3", 1),
    ("F8_E5M2", 1),
];

impl Dtype {
    pub fn size(self) -> usize {
        match self {
            Dtype::F32 => 4,
            Dtype::F16 => 2,
            Dtype::I8 => 1,
            Dtype::Other { size, .. } => size,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Dtype::F32 => "F32",
            Dtype::F16 => "F16",
            Dtype::I8 => "I8",
            Dtype::Other { name, .. } => name,
        }
    }
}

/// One tensor: its type, shape and bytes inside the file.
#[derive(Clone, Debug)]
pub struct TensorView<'a> {
    pub dtype: Dtype,
    pub shape: heapless::Vec<usize, MAX_DIMS>,
    pub bytes: &'a [u8],
}

impl From<JsonError> for Error {
    fn from(e: JsonError) -> Error {
        Error::File { reason: e.reason, offset: e.at + 8 }
    }
}

fn file_err<T>(reason: &'static str, offset: usize) -> Result<T, Error> {
    Err(Error::File { reason, offset })
}

/// A safetensors file's header and data, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct SafeTensors<'a> {
    header: Value<'a>,
    data: &'a [u8],
}

impl<'a> SafeTensors<'a> {
    /// Check the header (its length, its JSON, every tensor entry's type, shape and byte
    /// range) and keep it for lookups.
    pub fn parse(bytes: &'a [u8]) -> Result<SafeTensors<'a>, Error> {
        if bytes.len() < 8 {
            return file_err("shorter than a safetensors header length (8 bytes): truncated?", 0);
        }
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(&bytes[..8]);
        let n = u64::from_le_bytes(len8);
        if n > MAX_HEADER as u64 {
            return file_err(
                "the first 8 bytes, read as the header length, declare more than 100 MB: not a safetensors file, or a corrupt one",
                0,
            );
        }
        let n = n as usize;
        if 8 + n > bytes.len() {
            return file_err("the header length runs past the end of the file (truncated?)", 0);
        }
        let header = Value::parse(&bytes[8..8 + n])?;
        let st = SafeTensors { header, data: &bytes[8 + n..] };
        // every entry well formed, and the data exactly covered
        let mut covered = 0usize;
        header.members(|key, v| {
            if key.is("__metadata__") {
                return Ok(());
            }
            let t = st.entry(key, v)?;
            covered += t.bytes.len();
            Ok::<(), Error>(())
        })?;
        if covered != st.data.len() {
            return file_err("the tensors do not cover the data exactly (truncated, padded or overlapping)", 8 + n);
        }
        Ok(st)
    }

    fn entry(&self, key: Str<'a>, v: Value<'a>) -> Result<TensorView<'a>, Error> {
        let at = v.offset() + 8;
        let dtype = match v.get("dtype")? {
            Some(d) => {
                let d = d.str()?;
                if d.is("F32") {
                    Dtype::F32
                } else if d.is("F16") {
                    Dtype::F16
                } else if d.is("I8") {
                    Dtype::I8
                } else {
                    match OTHER_DTYPES.iter().find(|(n, _)| d.is(n)) {
                        Some(&(name, size)) => Dtype::Other { name, size },
                        None => return file_err("a tensor's dtype is not a safetensors type", at),
                    }
                }
            }
            None => return file_err("a tensor entry has no dtype", at),
        };
        let mut dims = heapless::Vec::<usize, MAX_DIMS>::new();
        match v.get("shape")? {
            Some(s) => s.items(|d| {
                let d = d.usize()?;
                dims.push(d).or(file_err("a tensor has more than 8 dimensions", at))
            })?,
            None => return file_err("a tensor entry has no shape", at),
        }
        let mut offsets = [0usize; 2];
        let mut k = 0;
        match v.get("data_offsets")? {
            Some(o) => o.items(|x| {
                if k == 2 {
                    return file_err("data_offsets has more than two entries", at);
                }
                offsets[k] = x.usize()?;
                k += 1;
                Ok::<(), Error>(())
            })?,
            None => return file_err("a tensor entry has no data_offsets", at),
        }
        let elements = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        let nbytes = elements.and_then(|e| e.checked_mul(dtype.size()));
        let (a, b) = (offsets[0], offsets[1]);
        if k != 2 || a > b || b > self.data.len() {
            return file_err("a tensor's data_offsets lie outside the data (truncated?)", at);
        }
        if nbytes != Some(b - a) {
            return file_err("a tensor's byte range does not match its shape and dtype", at);
        }
        let _ = key;
        Ok(TensorView { dtype, shape: dims, bytes: &self.data[a..b] })
    }

    /// The tensor called `tensor`, if the file has it.
    pub fn tensor(&self, tensor: &str) -> Result<Option<TensorView<'a>>, Error> {
        let mut found = None;
        self.header.members(|k, v| {
            if found.is_none() && !k.is("__metadata__") && k.is(tensor) {
                found = Some(self.entry(k, v)?);
            }
            Ok::<(), Error>(())
        })?;
        Ok(found)
    }

    /// The `__metadata__` string `key`, escapes unresolved (see [`Str::unescape_into`]).
    pub fn metadata(&self, key: &str) -> Result<Option<Str<'a>>, Error> {
        match self.header.get("__metadata__")? {
            Some(m) => match m.get(key)? {
                Some(v) => Ok(Some(v.str()?)),
                None => Ok(None),
            },
            None => Ok(None),
        }
    }

    /// Each `__metadata__` entry (key, value), escapes unresolved; a value that is not a
    /// string is an error.
    pub fn metadata_entries(&self, mut f: impl FnMut(Str<'a>, Str<'a>)) -> Result<(), Error> {
        match self.header.get("__metadata__")? {
            Some(m) => m.members(|k, v| {
                f(k, v.str()?);
                Ok::<(), Error>(())
            }),
            None => Ok(()),
        }
    }

    /// Each tensor's name (escapes unresolved) and view, in the header's order: one pass over
    /// the header (looking each name up with [`SafeTensors::tensor`] would be quadratic).
    pub fn tensors(&self, mut f: impl FnMut(Str<'a>, TensorView<'a>) -> Result<(), Error>) -> Result<(), Error> {
        self.header.members(|k, v| if k.is("__metadata__") { Ok(()) } else { f(k, self.entry(k, v)?) })
    }

    /// Each tensor's name (escapes unresolved), in the header's order.
    pub fn names(&self, mut f: impl FnMut(Str<'a>)) -> Result<(), Error> {
        self.header.members(|k, _| {
            if !k.is("__metadata__") {
                f(k);
            }
            Ok::<(), Error>(())
        })
    }
}

impl<'a> TensorView<'a> {
    /// The values of an F32 tensor, in place.
    pub fn f32s(&self, tensor: &str) -> Result<&'a [f32], Error> {
        self.typed(tensor, Dtype::F32)
    }

    /// The values of an F16 tensor, in place.
    pub fn f16s(&self, tensor: &str) -> Result<&'a [f16], Error> {
        self.typed(tensor, Dtype::F16)
    }

    /// The values of an I8 tensor, in place.
    pub fn i8s(&self, tensor: &str) -> Result<&'a [i8], Error> {
        if self.dtype != Dtype::I8 {
            return Err(Error::TensorDtype { name: name(tensor), found: self.dtype.as_str() });
        }
        Ok(bytemuck::cast_slice(self.bytes))
    }

    fn typed<T: bytemuck::AnyBitPattern>(&self, tensor: &str, dtype: Dtype) -> Result<&'a [T], Error> {
        if self.dtype != dtype {
            return Err(Error::TensorDtype { name: name(tensor), found: self.dtype.as_str() });
        }
        if cfg!(target_endian = "big") {
            return Err(Error::Misaligned {
                name: name(tensor),
                reason: "a big-endian target needs the values swapped",
            });
        }
        bytemuck::try_cast_slice(self.bytes)
            .map_err(|_| Error::Misaligned { name: name(tensor), reason: "its bytes are not aligned to its type" })
    }

    /// The shape as reported in errors.
    pub fn error_shape(&self) -> crate::error::Shape {
        shape(&self.shape)
    }
}
