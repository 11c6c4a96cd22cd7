//! Which backend a [`crate::Generator`] runs a model on.

use crate::engine::packs::Prepared;
use crate::engine::Threaded;
use crate::model::Model;
use mofusion_core::{Compute, Scalar};

/// A backend a [`crate::Generator`] runs on: given the model, the backend it should use
/// (with the model's packed weights when it has kernels that read them).
pub trait Backend: Compute {
    fn for_model<'a>(&'a self, model: &'a Model) -> Box<dyn Compute + 'a>;
}

impl Backend for Threaded {
    fn for_model<'a>(&'a self, model: &'a Model) -> Box<dyn Compute + 'a> {
        Box::new(Prepared { threaded: self, packs: model.packs() })
    }
}

impl Backend for Scalar {
    fn for_model<'a>(&'a self, _model: &'a Model) -> Box<dyn Compute + 'a> {
        Box::new(Scalar)
    }
}
