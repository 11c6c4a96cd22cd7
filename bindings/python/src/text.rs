//! `mofusion.TextEncoder`: free text → token features on the CPU, for a text model.

use crate::errors::{error, Kind, OrRaise};
use mofusion::model::text_encoder::TextModel;
use numpy::PyArray2;
use pyo3::prelude::*;
use std::sync::Arc;

/// A text encoder (`mofusion-export text-encoder … --vocab`): a BERT- or CLIP-style
/// transformer with its tokenizer.
#[pyclass(module = "mofusion", frozen)]
pub struct TextEncoder {
    model: Arc<TextModel>,
}

impl TextEncoder {
    /// Token features `[tokens, width]` of `text`, and the token count.
    pub fn encode(&self, py: Python<'_>, text: &str) -> PyResult<(Vec<f32>, usize)> {
        let model = &self.model;
        let (features, tokens, _cut) =
            py.detach(|| model.encode_text(mofusion::Threaded::global(), text)).or_raise(Kind::Request)?;
        Ok((features, tokens))
    }
}

#[pymethods]
impl TextEncoder {
    /// Load a text-encoder file.
    ///
    /// Raises:
    ///     ModelError: the file cannot be read or is not a text encoder.
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<TextEncoder> {
        let model =
            py.detach(|| TextModel::load(&path)).map_err(|e| error(Kind::Model, format!("{}: {e}", path.display())))?;
        Ok(TextEncoder { model: Arc::new(model) })
    }

    /// The token features of ``text``: float32 ``[tokens, width]``, what
    /// ``Model.generate(condition=…)`` takes (text longer than the encoder's positions is cut).
    fn __call__<'py>(&self, py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (features, tokens) = self.encode(py, text)?;
        let width = features.len() / tokens.max(1);
        let a = ndarray::Array2::from_shape_vec((tokens, width), features)
            .map_err(|e| error(Kind::Request, e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, a))
    }
}
