//! What goes in and out of the runtime as files and buffers: audio (decoding and
//! resampling), `.npy`, BVH, motion files of any supported kind, and atomic writes.

pub mod atomic;
pub mod audio;
pub mod bvh;
pub mod motion;
pub mod npy;
pub mod resample;
