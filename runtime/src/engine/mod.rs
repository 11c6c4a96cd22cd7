//! The threaded engine: SIMD products per instruction set (`gemm`), a worker pool that
//! allocates nothing per job (`pool`), the weights packed once per model (`packs`), and the
//! [`Threaded`] backend that puts them behind the core's `Compute` trait.

pub mod flops;
pub mod gemm;
pub mod packs;
pub mod pool;
pub mod threaded;

pub use threaded::Threaded;
