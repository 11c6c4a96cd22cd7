//! The tensors of a safetensors file in memory, native-endian and aligned (one buffer per
//! stored type), served to the core as weight views. Shared by model files and text-encoder
//! files.

use crate::error::LoadError;
use half::f16;
use mofusion_core::error::{name, shape};
use mofusion_core::file::Dtype as D;
use mofusion_core::{Error, Role, Weight, WeightSource};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::ops::Range;

/// Suffix of the per-output-channel scales of an int8 weight: `X.weight` → `X.weight.scale`.
pub const SCALE_SUFFIX: &str = ".scale";

/// Where a tensor's values are: a range of the buffer of its type.
#[derive(Clone, Debug)]
enum Storage {
    F32(Range<usize>),
    F16(Range<usize>),
    I8(Range<usize>),
}

/// One tensor of the file: its data type as stored, shape, and where its values are.
#[derive(Clone, Debug)]
pub struct TensorEntry {
    pub dtype: String,
    pub shape: Vec<usize>,
    storage: Storage,
}

/// The values of one stored type: copied into the store, or a view of a borrowed file image.
#[derive(Debug)]
enum Buf<T: 'static> {
    Owned(Vec<T>),
    Image(&'static [T]),
}

impl<T> Default for Buf<T> {
    fn default() -> Self {
        Buf::Owned(Vec::new())
    }
}

impl<T> std::ops::Deref for Buf<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match self {
            Buf::Owned(v) => v,
            Buf::Image(s) => s,
        }
    }
}

impl<T> Buf<T> {
    fn owned(&mut self) -> &mut Vec<T> {
        if let Buf::Image(s) = self {
            debug_assert!(s.is_empty(), "a store is built owned or borrowed, not both");
            *self = Buf::Owned(Vec::new());
        }
        match self {
            Buf::Owned(v) => v,
            Buf::Image(_) => unreachable!("replaced above"),
        }
    }
}

#[derive(Debug, Default)]
pub struct TensorStore {
    f32s: Buf<f32>,
    f16s: Buf<f16>,
    i8s: Buf<i8>,
    /// Whether the tensors are views of a borrowed file image (not copies).
    pub in_place: bool,
    pub tensors: BTreeMap<String, TensorEntry>,
    pub metadata: HashMap<String, String>,
    pub file_bytes: usize,
}

/// A [`mofusion_core::file::json::Str`] as a `String` (a malformed escape as U+FFFD).
fn string(s: mofusion_core::file::json::Str) -> String {
    s.chars().map(|c| c.unwrap_or('\u{fffd}')).collect()
}

type Entries = (BTreeMap<String, TensorEntry>, HashMap<String, String>);

/// The tensor table and metadata of `bytes`, each tensor's storage from `place` (`None` from
/// it: give up, `Ok(None)`); a tensor of another type than F32, F16 and I8 is refused by name.
fn read_entries(
    bytes: &[u8],
    place: &mut dyn FnMut(&mofusion_core::file::TensorView) -> Option<Storage>,
) -> Result<Option<Entries>, LoadError> {
    use mofusion_core::file::SafeTensors;
    let format = |e: Error| LoadError::Format { reason: e.to_string() };
    let st = SafeTensors::parse(bytes).map_err(format)?;
    let mut metadata = HashMap::new();
    st.metadata_entries(|k, v| {
        metadata.insert(string(k), string(v));
    })
    .map_err(format)?;
    let mut tensors = BTreeMap::new();
    let mut failure = None;
    let mut gave_up = false;
    let walked = st.tensors(|k, view| {
        if failure.is_some() || gave_up {
            return Ok(());
        }
        let n = string(k);
        if let D::Other { name, .. } = view.dtype {
            failure = Some(LoadError::Dtype { name: n, dtype: name.to_string() });
            return Ok(());
        }
        match tensors.entry(n) {
            std::collections::btree_map::Entry::Occupied(o) => {
                let reason = format!("tensor `{}` appears twice in the header", o.key());
                failure = Some(LoadError::Format { reason });
            }
            std::collections::btree_map::Entry::Vacant(v) => match place(&view) {
                Some(storage) => {
                    v.insert(TensorEntry {
                        dtype: view.dtype.as_str().to_string(),
                        shape: view.shape.to_vec(),
                        storage,
                    });
                }
                None => gave_up = true,
            },
        }
        Ok(())
    });
    walked.map_err(format)?;
    if let Some(e) = failure {
        return Err(e);
    }
    if gave_up {
        return Ok(None);
    }
    Ok(Some((tensors, metadata)))
}

impl TensorStore {
    /// Parse a safetensors file's bytes with the core's reader (`mofusion_core::file`, the
    /// one parser of model files) and copy its F32, F16 and I8 tensors into aligned,
    /// native-endian buffers (so any file loads, aligned or not); other types are refused.
    pub fn from_bytes(bytes: &[u8]) -> Result<TensorStore, LoadError> {
        let mut store = TensorStore { file_bytes: bytes.len(), ..Default::default() };
        let (f32s, f16s, i8s) = (store.f32s.owned(), store.f16s.owned(), store.i8s.owned());
        let mut place = |view: &mofusion_core::file::TensorView| -> Option<Storage> {
            let data = view.bytes;
            Some(match view.dtype {
                D::F32 => {
                    let start = f32s.len();
                    f32s.extend(data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
                    Storage::F32(start..f32s.len())
                }
                D::F16 => {
                    let start = f16s.len();
                    f16s.extend(data.chunks_exact(2).map(|b| f16::from_bits(u16::from_le_bytes([b[0], b[1]]))));
                    Storage::F16(start..f16s.len())
                }
                D::I8 => {
                    let start = i8s.len();
                    i8s.extend(data.iter().map(|&b| b as i8));
                    Storage::I8(start..i8s.len())
                }
                D::Other { .. } => return None,
            })
        };
        let (tensors, metadata) = read_entries(bytes, &mut place)?.expect("copying places every tensor");
        store.tensors = tensors;
        store.metadata = metadata;
        Ok(store)
    }

    /// [`TensorStore::from_bytes`] over a file image that stays where it is: every tensor a
    /// view of `image`, nothing copied, when the image is 8-byte aligned, the target little
    /// endian and every tensor aligned in the file (as `mofusion-export convert` writes them);
    /// otherwise the tensors are copied as `from_bytes` does (`in_place` says which).
    pub fn from_image(image: &'static [u8]) -> Result<TensorStore, LoadError> {
        let base = image.as_ptr() as usize;
        let views = (
            bytemuck::try_cast_slice::<u8, f32>(&image[..image.len() / 4 * 4]),
            bytemuck::try_cast_slice::<u8, f16>(&image[..image.len() / 2 * 2]),
        );
        let (Ok(f32s), Ok(f16s)) = views else { return TensorStore::from_bytes(image) };
        if cfg!(target_endian = "big") || !base.is_multiple_of(8) {
            return TensorStore::from_bytes(image);
        }
        let mut place = |view: &mofusion_core::file::TensorView| -> Option<Storage> {
            let at = view.bytes.as_ptr() as usize - base;
            let size = view.dtype.size();
            let n = view.bytes.len() / size;
            if !at.is_multiple_of(size) {
                return None;
            }
            Some(match view.dtype {
                D::F32 => Storage::F32(at / 4..at / 4 + n),
                D::F16 => Storage::F16(at / 2..at / 2 + n),
                D::I8 => Storage::I8(at..at + n),
                D::Other { .. } => return None,
            })
        };
        match read_entries(image, &mut place)? {
            Some((tensors, metadata)) => Ok(TensorStore {
                f32s: Buf::Image(f32s),
                f16s: Buf::Image(f16s),
                i8s: Buf::Image(bytemuck::cast_slice::<u8, i8>(image)),
                in_place: true,
                tensors,
                metadata,
                file_bytes: image.len(),
            }),
            None => TensorStore::from_bytes(image),
        }
    }

    /// The index of the first NaN or infinite value of tensor `name` (F32 or F16), if any.
    pub fn first_non_finite(&self, name: &str) -> Option<usize> {
        match self.tensors.get(name).map(|t| &t.storage) {
            Some(Storage::F32(r)) => self.f32s[r.clone()].iter().position(|v| !v.is_finite()),
            Some(Storage::F16(r)) => self.f16s[r.clone()].iter().position(|v| !v.is_finite()),
            _ => None,
        }
    }

    /// An F32 tensor's values (empty for another type or a missing name).
    pub fn f32_values(&self, tensor: &str) -> &[f32] {
        match self.tensors.get(tensor).map(|t| &t.storage) {
            Some(Storage::F32(r)) => &self.f32s[r.clone()],
            _ => &[],
        }
    }

    /// A weight source over this store that records the names it served.
    pub fn source(&self) -> Source<'_> {
        Source { store: self, used: BTreeSet::new() }
    }

    /// The first tensor of the file that `used` does not contain.
    pub fn first_unused(&self, used: &BTreeSet<String>) -> Option<&str> {
        self.tensors.keys().find(|n| !used.contains(*n)).map(String::as_str)
    }
}

/// Serves a [`TensorStore`]'s tensors to the core, recording which ones were asked for.
pub struct Source<'m> {
    store: &'m TensorStore,
    pub used: BTreeSet<String>,
}

impl<'m> WeightSource<'m> for Source<'m> {
    fn tensor(&mut self, tensor: &str, expected: &[usize], _role: Role) -> Result<Weight<'m>, Error> {
        let m = self.store;
        let entry = m.tensors.get(tensor).ok_or_else(|| Error::MissingTensor { name: name(tensor) })?;
        if entry.shape != expected {
            return Err(Error::TensorShape {
                name: name(tensor),
                expected: shape(expected),
                found: shape(&entry.shape),
            });
        }
        self.used.insert(tensor.to_string());
        Ok(match &entry.storage {
            Storage::F32(r) => Weight::F32(&m.f32s[r.clone()]),
            Storage::F16(r) => Weight::F16(&m.f16s[r.clone()]),
            Storage::I8(r) => {
                let scale_name = format!("{tensor}{SCALE_SUFFIX}");
                let scale = match m.tensors.get(&scale_name).map(|e| &e.storage) {
                    Some(Storage::F32(sr)) => &m.f32s[sr.clone()],
                    Some(_) => return Err(Error::TensorDtype { name: name(&scale_name), found: "not F32" }),
                    None => return Err(Error::MissingTensor { name: name(&scale_name) }),
                };
                self.used.insert(scale_name);
                Weight::I8 { q: &m.i8s[r.clone()], scale }
            }
        })
    }
}
