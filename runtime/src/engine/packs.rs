//! Weights packed once per model into the panels of the CPU's kernels ([`Packs`]), and the
//! backend that uses them ([`Prepared`]): the denoiser's products then read B in place
//! instead of gathering it from PyTorch's layout at every call.
//!
//! Which matrices a model multiplies by (every Linear, every tap of every convolution) is
//! learnt by one forward pass through a [`Compute`] that records them and computes nothing.

use crate::engine::gemm::{self, Isa, Packed};
use crate::engine::threaded::Threaded;
use mofusion_core::compute::WeightMat;
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Conditioning, Config, Context, MatRef, NoProbe, Plan, Product, Scalar, Taps, UNet};
use std::collections::{HashMap, HashSet};
use std::sync::Mutex;

/// A weight matrix as the layers address it: the stored tensor's first element, the view's
/// offset and strides, and its `k × n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Key {
    ptr: usize,
    offset: usize,
    rs: usize,
    cs: usize,
    k: usize,
    n: usize,
}

impl Key {
    fn of(b: &WeightMat, k: usize, n: usize) -> Key {
        let ptr = match b.weight {
            mofusion_core::Weight::F32(d) => d.as_ptr() as usize,
            mofusion_core::Weight::F16(d) => d.as_ptr() as usize,
            mofusion_core::Weight::I8 { q, .. } => q.as_ptr() as usize,
        };
        Key { ptr, offset: b.offset, rs: b.rs, cs: b.cs, k, n }
    }
}

/// A [`Key`]'s hash: each word folded in by a rotation, an exclusive or and a multiply. std's
/// SipHash is keyed against hostile input, which a model's own addresses are not, and its
/// cost was most of the lookup every product makes on the calling thread (a serial part of
/// a threaded step).
#[derive(Default)]
struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        bytes.iter().for_each(|&b| self.write_u64(b as u64));
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

type KeyMap = HashMap<Key, Packed, std::hash::BuildHasherDefault<KeyHasher>>;

/// Every weight matrix of one model, packed for one instruction set.
#[derive(Debug, Default)]
pub struct Packs {
    isa: Option<Isa>,
    map: KeyMap,
}

impl Packs {
    /// The matrices `unet` multiplies by, packed for `isa`, their
    /// elements in one block of huge pages ([`Packed::all_in_arena`]). `owns` tells a
    /// model's own tensors by address (a product by anything else is not a weight).
    pub fn new(unet: &UNet, cfg: &Config, owns: &dyn Fn(usize) -> bool, isa: Isa) -> Packs {
        // each matrix once (a layer may be recorded more than once), all in one arena
        let mut seen = HashSet::new();
        let mut list = used_weights(unet, cfg, probe_frames(cfg), owns);
        list.retain(|(b, k, n)| seen.insert(Key::of(b, *k, *n)));
        let packed = Packed::all_in_arena(isa, &list);
        let map = list.iter().zip(packed).map(|((b, k, n), p)| (Key::of(b, *k, *n), p)).collect();
        Packs { isa: Some(isa), map }
    }

    /// Matrices packed.
    pub fn len(&self) -> usize {
        self.map.len()
    }

    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// Bytes the packed copies take.
    pub fn bytes(&self) -> usize {
        gemm::packed_bytes(self.map.values())
    }

    fn get(&self, isa: Isa, b: &WeightMat, k: usize, n: usize) -> Option<&Packed> {
        if self.isa != Some(isa) {
            return None;
        }
        self.map.get(&Key::of(b, k, n))
    }
}

/// Records the weight products of a forward pass and computes nothing (its outputs are
/// whatever the buffers held: only the list is used).
struct Recorder<'w> {
    seen: Mutex<Vec<(WeightMat<'w>, usize, usize)>>,
}

impl Compute for Recorder<'_> {
    fn gemm(&self, _p: Product<MatRef>) {}

    fn gemm_weight(&self, p: Product) {
        let (b, k, n) = (p.b, p.k, p.n);
        // SAFETY: only the lifetime changes: every B a layer of this model passes is a view of
        // the model's own tensors, which outlive the recorder (`used_weights` borrows `model`)
        let b: WeightMat<'static> = unsafe { core::mem::transmute::<WeightMat<'_>, WeightMat<'static>>(b) };
        self.seen.lock().unwrap_or_else(|e| e.into_inner()).push((b, k, n));
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        Scalar.for_each_chunk(data, chunk, f);
    }
}

/// The frames of the call [`Packs::new`] records: `frame_multiple × (kernel + 1)` has more
/// frames than taps at every level, so it multiplies by every tap of every convolution, as a
/// whole window does (a shorter call skips the taps that see only padding), and loading costs
/// the same whatever the model's window.
fn probe_frames(cfg: &Config) -> usize {
    cfg.frame_multiple() * (cfg.kernel + 1)
}

/// The weight matrices of one `frames`-long denoiser call (with its context and, for a
/// conditioned model, the null context), each with its `k × n`.
fn used_weights<'w>(
    unet: &UNet<'w>,
    cfg: &Config,
    frames: usize,
    owns: &dyn Fn(usize) -> bool,
) -> Vec<(WeightMat<'w>, usize, usize)> {
    let tokens = cfg.tokens_for(frames).max(1);
    let Ok(plan) = Plan::sampling(cfg, frames, tokens, true) else { return Vec::new() };
    let mut buf = vec![0.0f32; plan.floats];
    let Ok(mut ws) = Workspace::new(plan, &mut buf) else { return Vec::new() };
    let rec = Recorder { seen: Mutex::new(Vec::new()) };
    if cfg.conditioning.kind != Conditioning::None {
        let features = vec![0.0f32; tokens * cfg.conditioning.input_dim];
        let ctx = Context { features: &features, tokens, mask: None };
        let _ = unet.set_context(&rec, &mut ws, Some(ctx), &mut NoProbe);
        let _ = unet.set_null_context(&rec, &mut ws, tokens, None);
    }
    let x = vec![0.0f32; frames * cfg.channels];
    let mut out = vec![0.0f32; frames * cfg.channels];
    let _ = unet.denoise(&rec, &mut ws, &x, frames, 0, &mut out, &mut NoProbe);
    let seen = rec.seen.into_inner().unwrap_or_else(|e| e.into_inner());
    // the model's own tensors only (a product by an activation, were a layer to make one,
    // is not a weight and would dangle once `buf` is gone)
    seen.into_iter().filter(|(b, _, _)| owns(Key::of(b, 0, 0).ptr)).collect()
}

/// [`Threaded`] with one model's packed weights: products by a packed matrix read it in
/// place, everything else runs as on the plain backend (the same bits either way).
pub struct Prepared<'a> {
    pub threaded: &'a Threaded,
    pub packs: &'a Packs,
}

impl Compute for Prepared<'_> {
    fn gemm(&self, p: Product<MatRef>) {
        self.threaded.gemm(p);
    }

    /// B read in place when packed.
    fn gemm_weight(&self, p: Product) {
        let (isa, pool) = (self.threaded.isa(), self.threaded.pool());
        match self.packs.get(isa, &p.b, p.k, p.n) {
            Some(packed) => gemm::gemm_packed(pool, p.with_b(packed)),
            None => gemm::gemm_weight(pool, isa, p),
        }
    }

    /// Each B read in place when packed.
    fn gemm_taps(&self, t: Taps) {
        let (isa, pool) = (self.threaded.isa(), self.threaded.pool());
        let (k, n) = (t.k, t.n);
        gemm::gemm_taps(pool, isa, t, &|b| self.packs.get(isa, b, k, n));
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        self.threaded.for_each_chunk(data, chunk, f);
    }

    fn activation(&self, f: mofusion_core::nn::Activation, xs: &mut [f32]) {
        self.threaded.activation(f, xs);
    }

    fn group_stats(
        &self,
        norm: &mofusion_core::nn::GroupNorm,
        x: &[f32],
        frames: usize,
    ) -> mofusion_core::nn::GroupStats {
        self.threaded.group_stats(norm, x, frames)
    }

    fn attention_head(&self, head: mofusion_core::compute::AttentionHead, scores: &mut [f32], out: &mut [f32]) {
        self.threaded.attention_head(head, scores, out);
    }

    fn for_each_item(&self, items: usize, bufs: [(&mut [f32], usize); 3], f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync)) {
        self.threaded.for_each_item(items, bufs, f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::BuildHasher;

    /// The short call records the weights a whole window multiplies by, for each committed
    /// tiny model (a call of `frame_multiple` frames once missed a third of them).
    #[test]
    fn the_probe_call_records_every_weight_of_a_window() {
        for kind in ["none", "audio", "text"] {
            let path = format!("{}/../tests/data/reference/tiny-{kind}.safetensors", env!("CARGO_MANIFEST_DIR"));
            let model = crate::Model::load(path).unwrap();
            let (unet, cfg) = (model.unet().unwrap(), model.core_config());
            let keys = |frames| -> HashSet<Key> {
                used_weights(&unet, cfg, frames, &|_| true).iter().map(|(b, k, n)| Key::of(b, *k, *n)).collect()
            };
            let window = model.config.file.window_frames;
            assert_eq!(keys(probe_frames(cfg)), keys(window), "tiny-{kind}");
            assert_ne!(keys(cfg.frame_multiple()), keys(window), "tiny-{kind}: the shortest call sees every tap");
        }
    }

    #[test]
    fn every_word_of_a_key_reaches_its_hash() {
        // a layer's matrix and its neighbours: each field moved by one, and the taps of one
        // convolution (offset 0..5, the same tensor), must not share a hash with it
        let base = Key { ptr: 0x7f3a_1c40_2000, offset: 0, rs: 5, cs: 1280, k: 256, n: 256 };
        let mut keys = vec![base];
        for f in 0..6 {
            for d in [1usize, 4, 1 << 20] {
                let mut k = base;
                let field = match f {
                    0 => &mut k.ptr,
                    1 => &mut k.offset,
                    2 => &mut k.rs,
                    3 => &mut k.cs,
                    4 => &mut k.k,
                    _ => &mut k.n,
                };
                *field = field.wrapping_add(d);
                keys.push(k);
            }
        }
        let hasher = std::hash::BuildHasherDefault::<KeyHasher>::default();
        let mut hashes: Vec<u64> = keys.iter().map(|k| hasher.hash_one(k)).collect();
        hashes.sort_unstable();
        hashes.dedup();
        assert_eq!(hashes.len(), keys.len(), "keys that differ in one word share a hash");
    }
}
