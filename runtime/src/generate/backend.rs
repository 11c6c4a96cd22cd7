//! Which backend a [`crate::Generator`] runs a model on.

use crate::engine::gemm::Isa;
use crate::engine::packs::{Packs, Prepared};
use crate::engine::Threaded;
use crate::model::Model;
use mofusion_core::{Compute, Scalar};

/// A backend a [`crate::Generator`] runs on: given the model, the backend it should use
/// (with the model's packed weights when it has kernels that read them).
pub trait Backend: Compute {
    fn for_model<'a>(&'a self, model: &'a Model) -> Box<dyn Compute + 'a>;
}

/// `model`'s weight matrices packed for `isa`'s kernels (none for a model whose U-Net does not
/// load, which the generator refuses anyway).
pub fn packs_for(model: &Model, isa: Isa) -> Packs {
    model.unet().map_or_else(|_| Packs::default(), |unet| Packs::new(&unet, isa))
}

/// The model's weights packed for this backend's kernels, owned by the generator: a caller
/// that makes many generators of one model keeps [`packs_for`] and hands a [`Prepared`].
impl Backend for Threaded {
    fn for_model<'a>(&'a self, model: &'a Model) -> Box<dyn Compute + 'a> {
        Box::new(Prepared { threaded: self, packs: packs_for(model, self.isa()) })
    }
}

/// Packs made once (for this model: packs of another model are never used, only slower).
impl Backend for Prepared<'_> {
    fn for_model<'a>(&'a self, _model: &'a Model) -> Box<dyn Compute + 'a> {
        Box::new(Prepared { threaded: self.threaded, packs: self.packs })
    }
}

impl Backend for Scalar {
    fn for_model<'a>(&'a self, _model: &'a Model) -> Box<dyn Compute + 'a> {
        Box::new(Scalar)
    }
}
