//! Shared helpers of the end-to-end tests: reading reference vectors and taking files apart;
//! the tolerances and metrics are `mofusion_export::tolerance`'s.

use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The committed reference vectors (`export/python/dump_reference.py --sizes tiny`).
pub fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/reference")
}

/// The committed motion-channel vectors (`export/python/dump_representation.py`).
pub fn representation_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/representation")
}

/// The committed sampler vectors (`export/python/dump_sampler.py`).
pub fn sampler_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sampler")
}

/// The one table of named tolerances, NMSE and max-abs, and the layer-collecting probe.
pub use mofusion_export::tolerance::{
    max_abs, nmse, Tolerance, F32_VS_REFERENCE, MOTION_CHANNELS_VS_REFERENCE, SAMPLER_VS_REFERENCE,
};
pub use mofusion_export::vectors::Vectors;
pub use mofusion_export::verify::Collect;

/// A safetensors file taken apart, to be changed and written again (for bad-input tests).
pub struct RawFile {
    pub tensors: BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)>,
    pub metadata: std::collections::HashMap<String, String>,
}

impl RawFile {
    pub fn read(path: &Path) -> RawFile {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        RawFile::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> RawFile {
        let (_, meta) = SafeTensors::read_metadata(bytes).unwrap();
        let st = SafeTensors::deserialize(bytes).unwrap();
        let tensors =
            st.tensors().into_iter().map(|(n, v)| (n, (v.dtype(), v.shape().to_vec(), v.data().to_vec()))).collect();
        RawFile { tensors, metadata: meta.metadata().clone().unwrap_or_default() }
    }

    /// The config JSON, to edit.
    pub fn config(&self) -> serde_json::Value {
        serde_json::from_str(&self.metadata["config"]).unwrap()
    }

    pub fn set_config(&mut self, config: &serde_json::Value) {
        self.metadata.insert("config".into(), config.to_string());
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let views: Vec<(String, safetensors::tensor::TensorView)> = self
            .tensors
            .iter()
            .map(|(n, (d, s, b))| (n.clone(), safetensors::tensor::TensorView::new(*d, s.clone(), b).unwrap()))
            .collect();
        safetensors::serialize(views, Some(self.metadata.clone())).unwrap()
    }
}

/// A committed `tiny` model (`kind`: none, audio or text) and its 120-frame reference vectors:
/// the input's frames and context tokens, and its key mask.
pub struct TinyCase {
    pub model: mofusion_runtime::Model,
    pub vectors: Vectors,
    pub frames: usize,
    pub tokens: usize,
    pub mask: Vec<bool>,
}

impl TinyCase {
    pub fn load(kind: &str) -> TinyCase {
        let dir = reference_dir();
        let model = mofusion_runtime::Model::load(dir.join(format!("tiny-{kind}.safetensors"))).unwrap();
        let vectors = Vectors::read(&dir.join(format!("tiny-{kind}-120.safetensors"))).unwrap();
        let (frames, tokens) = (vectors.shape("input.x_t")[0], vectors.shape("input.context")[0]);
        let mask = vectors.get("input.mask").iter().map(|&m| m != 0.0).collect();
        TinyCase { model, vectors, frames, tokens, mask }
    }

    /// The vectors' context (none for the unconditioned model).
    pub fn context(&self) -> Option<mofusion_core::Context<'_>> {
        let features = self.vectors.get("input.context");
        (self.tokens > 0).then(|| mofusion_core::Context { features, tokens: self.tokens, mask: Some(&self.mask) })
    }
}
