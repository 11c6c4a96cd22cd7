//! The arithmetic every backend must match bit for bit, in its reference form: activations
//! (element-wise and the attention softmax), the exponential they are built on, and the
//! norms' statistics. Below the `Compute` trait, which names them; the layers (`nn`) above it.

pub mod activation;
pub mod fastmath;
pub mod norm;
pub mod softmax;
