//! The threads a model's generations run on.

use crate::errors::{error, Kind};
use mofusion::Threaded;
use pyo3::prelude::*;
use std::sync::Arc;

/// The backend a model runs on: its own pool of `threads`, or the process's (one per core).
#[derive(Clone)]
pub enum Engine {
    Global,
    Own(Arc<Threaded>),
}

impl Engine {
    pub fn new(threads: Option<usize>) -> PyResult<Engine> {
        match threads {
            None => Ok(Engine::Global),
            Some(n) if (1..=256).contains(&n) => Ok(Engine::Own(Arc::new(Threaded::new(n)))),
            Some(n) => Err(error(Kind::Request, format!("threads={n}: must be in 1..=256"))),
        }
    }

    pub fn get(&self) -> &Threaded {
        match self {
            Engine::Global => Threaded::global(),
            Engine::Own(t) => t,
        }
    }
}
