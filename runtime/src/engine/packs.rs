//! Weights packed once per model into the panels of the CPU's kernels ([`Packs`]), and the
//! backend that uses them ([`Prepared`]): the denoiser's products then read B in place
//! instead of gathering it from PyTorch's layout at every call.
//!
//! The U-Net numbers its weight matrices as it loads them (every Linear, every tap of every
//! convolution: [`WeightMat::slot`]) and lists them ([`UNet::matrices`]); a pack sits at its
//! matrix's slot, so a product finds it by index.

use crate::engine::gemm::{self, Isa, Packed};
use crate::engine::threaded::Threaded;
use mofusion_core::compute::WeightMat;
use mofusion_core::{Compute, MatRef, Product, Taps, UNet, Weight};
use std::borrow::Borrow;

/// Where a matrix's elements start, and its view: a pack is used only for the very matrix it
/// was made from (a slot of another model's U-Net would find a view that differs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct View {
    ptr: usize,
    offset: usize,
    rs: usize,
    cs: usize,
    k: usize,
    n: usize,
}

impl View {
    fn of(b: &WeightMat, k: usize, n: usize) -> View {
        let ptr = match b.weight {
            Weight::F32(d) => d.as_ptr() as usize,
            Weight::F16(d) => d.as_ptr() as usize,
            Weight::I8 { q, .. } => q.as_ptr() as usize,
        };
        View { ptr, offset: b.offset, rs: b.rs, cs: b.cs, k, n }
    }
}

/// Every weight matrix of one model, packed for one instruction set, at its slot.
#[derive(Debug, Default)]
pub struct Packs {
    isa: Option<Isa>,
    slots: Vec<Option<(View, Packed)>>,
}

impl Packs {
    /// The matrices `unet` multiplies by, packed for `isa`, their elements in one block of
    /// huge pages ([`Packed::all_in_arena`]).
    pub fn new(unet: &UNet, isa: Isa) -> Packs {
        let mut list = Vec::new();
        unet.matrices(&mut |b, k, n| list.push((b, k, n)));
        let count = list.iter().filter_map(|(b, _, _)| b.slot).max().map_or(0, |s| s as usize + 1);
        let mut slots: Vec<Option<(View, Packed)>> = (0..count).map(|_| None).collect();
        for ((b, k, n), p) in list.iter().zip(Packed::all_in_arena(isa, &list)) {
            if let Some(s) = b.slot {
                slots[s as usize] = Some((View::of(b, *k, *n), p));
            }
        }
        Packs { isa: Some(isa), slots }
    }

    /// Matrices packed.
    pub fn len(&self) -> usize {
        self.slots.iter().flatten().count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes the packed copies take.
    pub fn bytes(&self) -> usize {
        gemm::packed_bytes(self.slots.iter().flatten().map(|(_, p)| p))
    }

    /// The pack of `b` (`k × n`) for `isa`, if it is one of these.
    fn get(&self, isa: Isa, b: &WeightMat, k: usize, n: usize) -> Option<&Packed> {
        if self.isa != Some(isa) {
            return None;
        }
        let (view, packed) = self.slots.get(b.slot? as usize)?.as_ref()?;
        (*view == View::of(b, k, n)).then_some(packed)
    }
}

/// [`Threaded`] with one model's packed weights (`P`: the packs, owned or borrowed): products
/// by a packed matrix read it in place, everything else runs as on the plain backend (the same
/// bits either way).
pub struct Prepared<'a, P: Borrow<Packs> = &'a Packs> {
    pub threaded: &'a Threaded,
    pub packs: P,
}

impl<P: Borrow<Packs> + Sync> Compute for Prepared<'_, P> {
    fn gemm(&self, p: Product<MatRef>) {
        self.threaded.gemm(p);
    }

    /// B read in place when packed.
    fn gemm_weight(&self, p: Product) {
        let (isa, pool) = (self.threaded.isa(), self.threaded.pool());
        match self.packs.borrow().get(isa, &p.b, p.k, p.n) {
            Some(packed) => gemm::gemm_packed(pool, p.with_b(packed)),
            None => gemm::gemm_weight(pool, isa, p),
        }
    }

    /// Each B read in place when packed.
    fn gemm_taps(&self, t: Taps) {
        let (isa, pool) = (self.threaded.isa(), self.threaded.pool());
        let (k, n) = (t.k, t.n);
        let packs = self.packs.borrow();
        gemm::gemm_taps(pool, isa, t, &|b| packs.get(isa, b, k, n));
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
    use mofusion_core::plan::Workspace;
    use mofusion_core::{Conditioning, Context, NoProbe, Plan, Scalar};
    use std::sync::Mutex;

    /// Looks up every weight product of a forward pass in `packs` (the bits are the scalar
    /// reference's: only the look-ups are used).
    struct Lookups<'p> {
        packs: &'p Packs,
        isa: Isa,
        /// (found, missed)
        seen: Mutex<(usize, usize)>,
    }

    impl Compute for Lookups<'_> {
        fn gemm(&self, p: Product<MatRef>) {
            Scalar.gemm(p)
        }
        fn gemm_weight(&self, p: Product) {
            let found = self.packs.get(self.isa, &p.b, p.k, p.n).is_some();
            let mut seen = self.seen.lock().unwrap();
            if found {
                seen.0 += 1
            } else {
                seen.1 += 1
            }
            drop(seen);
            Scalar.gemm_weight(p)
        }
        fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
            Scalar.for_each_chunk(data, chunk, f)
        }
    }

    /// Every weight product of a whole window (context, null context, denoiser) finds its
    /// pack, for each committed tiny model, and every tap of a window is packed.
    #[test]
    fn every_weight_product_of_a_window_finds_its_pack() {
        for kind in ["none", "audio", "text"] {
            let path = format!("{}/../tests/data/reference/tiny-{kind}.safetensors", env!("CARGO_MANIFEST_DIR"));
            let model = crate::Model::load(path).unwrap();
            let (unet, cfg) = (model.unet().unwrap(), model.core_config());
            let isa = Isa::detect();
            let packs = Packs::new(&unet, isa);
            let cx = Lookups { packs: &packs, isa, seen: Mutex::new((0, 0)) };
            let frames = model.config.file.window_frames;
            let tokens = cfg.tokens_for(frames).max(1);
            let plan = Plan::sampling(cfg, frames, tokens, true).unwrap();
            let mut buf = vec![0.0f32; plan.floats];
            let mut ws = Workspace::new(plan, &mut buf).unwrap();
            if cfg.conditioning.kind != Conditioning::None {
                let features = vec![0.1f32; tokens * cfg.conditioning.input_dim];
                let ctx = Context { features: &features, tokens, mask: None };
                unet.set_context(&cx, &mut ws, Some(ctx), &mut NoProbe).unwrap();
                unet.set_null_context(&cx, &mut ws, tokens, None).unwrap();
            }
            let x = vec![0.1f32; frames * cfg.channels];
            let mut out = vec![0.0f32; frames * cfg.channels];
            unet.denoise(&cx, &mut ws, &x, frames, 0, &mut out, &mut NoProbe).unwrap();
            let (found, missed) = *cx.seen.lock().unwrap();
            assert_eq!(missed, 0, "tiny-{kind}: {missed} weight products found no pack ({found} did)");
            assert!(found >= packs.len(), "tiny-{kind}: {found} products for {} packs", packs.len());
            // and a matrix of another view (the next tap's offset) is not taken for it
            let b = unet.final_conv.matrix(0);
            let moved = WeightMat { offset: b.offset + 1, ..b };
            assert!(packs.get(isa, &moved, cfg.dim, cfg.channels).is_none(), "tiny-{kind}");
        }
    }
}
