//! The threads a model's generations run on, and the model's weights packed for them.

use crate::errors::{error, Kind};
use mofusion::engine::packs::{Packs, Prepared};
use mofusion::Threaded;
use pyo3::prelude::*;
use std::sync::{Arc, OnceLock};

/// The backend a model runs on: its own pool of `threads`, or the process's (one per core).
#[derive(Clone)]
pub enum Threads {
    Global,
    Own(Arc<Threaded>),
}

/// A model's threads and its packed weights (made at the first generation, shared by clones).
#[derive(Clone)]
pub struct Engine {
    threads: Threads,
    packs: Arc<OnceLock<Packs>>,
}

impl Engine {
    pub fn new(threads: Option<usize>) -> PyResult<Engine> {
        let threads = match threads {
            None => Threads::Global,
            Some(n) if (1..=256).contains(&n) => Threads::Own(Arc::new(Threaded::new(n))),
            Some(n) => return Err(error(Kind::Request, format!("threads={n}: must be in 1..=256"))),
        };
        Ok(Engine { threads, packs: Arc::new(OnceLock::new()) })
    }

    pub fn get(&self) -> &Threaded {
        match &self.threads {
            Threads::Global => Threaded::global(),
            Threads::Own(t) => t,
        }
    }

    /// The backend for `model` (the one this engine was made with): its threads with the
    /// model's weights packed once for their kernels.
    pub fn backend(&self, model: &mofusion::Model) -> Prepared<'_> {
        let threaded = self.get();
        let packs = self.packs.get_or_init(|| mofusion::generate::packs_for(model, threaded.isa()));
        Prepared { threaded, packs }
    }
}
