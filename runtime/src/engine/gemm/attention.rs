//! One attention head in blocks of queries: kᵀ and v packed into panels once per head, then
//! for each block of rows the scores (`q·kᵀ`), their softmax and the product by `v` while the
//! block's scores are still in the L1 cache (they made three trips through memory, and kᵀ
//! and v were packed again by every product).
//!
//! The same kernels, strips, k blocks and softmax as [`super::sgemm`] and
//! [`super::activation`] run one after another, so the same bits; only the order of the
//! work changes.

use super::isa::KernelFor;
use super::kernels::{Strip, Tile};
use super::panels::{pack_strip, Panels, Strided};
use super::{Isa, KC, MR_MAX, NR_MAX};
use core::mem::MaybeUninit;
use mofusion_core::compute::AttentionHead;
use mofusion_core::nn::attention::{HEAD_BLOCK, HEAD_PANEL};
use mofusion_core::nn::Activation;
use mofusion_core::MatRef;

/// Strips of queries per block: with 12-row strips and 320 keys, 15 KB of scores.
const BLOCK_STRIPS: usize = 1;
// the plan's head scratch (`head_scratch`) has room for these blocks and panels
const _: () = assert!(MR_MAX * BLOCK_STRIPS <= HEAD_BLOCK && NR_MAX <= HEAD_PANEL);

/// `out ← softmax(q·kᵀ) · v` for one head, in blocks; false (and nothing written) when the
/// head does not take this path: a causal softmax (its mask needs the query's own index), a
/// head wider than [`KC`], or `scores` too short for the panels and one block.
pub fn attention_head(isa: Isa, h: &AttentionHead, scores: &mut [f32], out: &mut [f32]) -> bool {
    if super::attention_lanes::attention_head(isa, h, scores, out) {
        return true;
    }
    let (queries, keys, dh) = (h.queries, h.keys, h.dh);
    let Activation::Softmax { causal: false, .. } = h.softmax else { return false };
    if queries == 0 || keys == 0 || dh == 0 || dh > KC || h.q.cs != 1 {
        return false;
    }
    let (mr, nr) = (isa.mr_for(queries), isa.nr());
    let kernel = f32::kernel(isa, mr);
    // v's panels as narrow as the head when a kernel reads them so
    let (nv, pv_kernel) = isa.narrow_f32(mr, dh).unwrap_or((nr, kernel));
    let block = mr * BLOCK_STRIPS;
    let (kt_panels, v_panels) = (keys.div_ceil(nr), dh.div_ceil(nv));
    let (kt_len, v_len) = (kt_panels * dh * nr, v_panels * keys * nv);
    if kt_len + v_len + block * keys > scores.len() || out.len() < queries * dh {
        return false;
    }
    // SAFETY: MaybeUninit<f32> has f32's layout; every element is written before it is read
    let scratch = unsafe { &mut *(scores as *mut [f32] as *mut [MaybeUninit<f32>]) };
    let (kt_buf, rest) = scratch.split_at_mut(kt_len);
    let (v_buf, rest) = rest.split_at_mut(v_len);
    let s_buf = &mut rest[..block * keys];
    // kᵀ (`dh × keys`) and v (`keys × dh`) in panels of nr columns, every row of each
    let kt = Strided { data: h.k.data, offset: h.k.offset, rs: h.k.cs, cs: h.k.rs, n: keys, nr };
    for (p, buf) in kt_buf.chunks_exact_mut(dh * nr).enumerate() {
        kt.panel(p, 0, dh, buf);
    }
    let v = Strided { data: h.v.data, offset: h.v.offset, rs: h.v.rs, cs: h.v.cs, n: dh, nr: nv };
    for (p, buf) in v_buf.chunks_exact_mut(keys * nv).enumerate() {
        v.panel(p, 0, keys, buf);
    }
    // SAFETY: both were written in full above
    let (kt_buf, v_buf) = unsafe {
        (
            &*(kt_buf as *const [MaybeUninit<f32>] as *const [f32]),
            &*(v_buf as *const [MaybeUninit<f32>] as *const [f32]),
        )
    };
    let mut abuf = [MaybeUninit::<f32>::uninit(); MR_MAX * KC];
    let out_ptr = out.as_mut_ptr();
    for r0 in (0..queries).step_by(block) {
        let rows = block.min(queries - r0);
        let s_ptr = s_buf.as_mut_ptr() as *mut f32;
        // the block's scores: strips of q (in place when whole) times kᵀ's panels
        for s0 in (0..rows).step_by(mr) {
            let sr = mr.min(rows - s0);
            let i0 = r0 + s0;
            // in place when whole, or a short strip from mr rows before its end (its first
            // sums skipped) when q has them
            let (strip, skip) = if i0 + sr >= mr {
                let from = i0 + sr - mr;
                (Strip { a: h.q.data[h.q.offset + from * h.q.rs..].as_ptr(), rs: h.q.rs, ps: 1 }, mr - sr)
            } else {
                let packed = pack_strip(&h.q, &mut abuf, i0..i0 + sr, 0, dh, mr);
                (Strip { a: packed.as_ptr(), rs: 1, ps: mr }, 0)
            };
            for p in 0..kt_panels {
                let cols = nr.min(keys - p * nr);
                let c = s_ptr.wrapping_add(s0 * keys + p * nr);
                let tile = Tile {
                    c,
                    rs: keys,
                    cs: 1,
                    rows: sr,
                    cols,
                    add: false,
                    scale: core::ptr::null(),
                    skip,
                    phase: 0,
                    every: 1,
                    bias: core::ptr::null(),
                };
                // SAFETY: the strip holds mr × dh floats (rows of q, or packed), the panel
                // dh × nr, and the tile lies inside the block's scores
                unsafe { kernel(&strip, kt_buf[p * dh * nr..].as_ptr(), dh, &tile) };
            }
        }
        // SAFETY: the block's rows × keys scores were all written above
        let s = unsafe { core::slice::from_raw_parts_mut(s_ptr, rows * keys) };
        super::activation(isa, h.softmax, s);
        // the block's rows of out: its scores (in place when whole) times v's panels
        let sm = MatRef { data: s, offset: 0, rs: keys, cs: 1 };
        for (kb, k0) in (0..keys).step_by(KC).enumerate() {
            let kc = KC.min(keys - k0);
            for s0 in (0..rows).step_by(mr) {
                let sr = mr.min(rows - s0);
                let (strip, skip) = if s0 + sr >= mr {
                    let from = s0 + sr - mr;
                    (Strip { a: s[from * keys + k0..].as_ptr(), rs: keys, ps: 1 }, mr - sr)
                } else {
                    let packed = pack_strip(&sm, &mut abuf, s0..s0 + sr, k0, kc, mr);
                    (Strip { a: packed.as_ptr(), rs: 1, ps: mr }, 0)
                };
                for p in 0..v_panels {
                    let cols = nv.min(dh - p * nv);
                    let c = out_ptr.wrapping_add((r0 + s0) * dh + p * nv);
                    let tile = Tile {
                        c,
                        rs: dh,
                        cs: 1,
                        rows: sr,
                        cols,
                        add: kb > 0,
                        scale: core::ptr::null(),
                        skip,
                        phase: 0,
                        every: 1,
                        bias: core::ptr::null(),
                    };
                    // SAFETY: the strip holds mr × kc floats, the panel's rows k0.. hold
                    // kc × nv, and the tile lies inside out (queries × dh, checked above)
                    unsafe { pv_kernel(&strip, v_buf[p * keys * nv + k0 * nv..].as_ptr(), kc, &tile) };
                }
            }
        }
    }
    true
}
