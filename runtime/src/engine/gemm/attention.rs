//! One attention head in blocks of queries: kᵀ and v packed into panels once per head, then
//! for each block of rows the scores (`q·kᵀ`), their softmax and the product by `v` while the
//! block's scores are still in the L1 cache (they made three trips through memory, and kᵀ
//! and v were packed again by every product).
//!
//! The same kernels, strips, k blocks and softmax as [`super::sgemm`] and
//! [`super::activation`] run one after another, so the same bits; only the order of the
//! work changes.

use super::isa::KernelFor;
use super::kernels::{Kernel, Strip, Tile};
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
    let shape = Shape { mr, nr, nv, keys, dh };
    for r0 in (0..queries).step_by(block) {
        let rows = block.min(queries - r0);
        let s_ptr = s_buf.as_mut_ptr() as *mut f32;
        scores_of_block(&shape, kernel, &h.q, kt_buf, r0, rows, s_ptr, &mut abuf);
        // SAFETY: the block's rows × keys scores were all written above
        let s = unsafe { core::slice::from_raw_parts_mut(s_ptr, rows * keys) };
        super::activation(isa, h.softmax, s);
        values_of_block(&shape, pv_kernel, s, v_buf, rows, out_ptr.wrapping_add(r0 * dh), &mut abuf);
    }
    true
}

/// The tiles of one head's products.
struct Shape {
    /// Strip rows, kᵀ's panel width, v's panel width.
    mr: usize,
    nr: usize,
    nv: usize,
    keys: usize,
    dh: usize,
}

/// A `rows × cols` tile of a row-major C at `c` with row stride `rs`, added into when `add`,
/// its first `skip` rows' sums skipped (a short strip read from rows before it).
fn tile(c: *mut f32, rs: usize, rows: usize, cols: usize, add: bool, skip: usize) -> Tile {
    Tile { c, rs, cs: 1, rows, cols, add, scale: core::ptr::null(), skip, phase: 0, every: 1, bias: core::ptr::null() }
}

/// The scores of queries `r0..r0 + rows` (`q·kᵀ`, `rows × keys` at `s_ptr`): strips of q (in
/// place when whole, or a short strip from `mr` rows before its end when q has them) times
/// kᵀ's panels.
// the block's pieces, handed in one by one as the loop has them
#[allow(clippy::too_many_arguments)]
fn scores_of_block(
    sh: &Shape,
    kernel: Kernel<f32>,
    q: &MatRef,
    kt_buf: &[f32],
    r0: usize,
    rows: usize,
    s_ptr: *mut f32,
    abuf: &mut [MaybeUninit<f32>],
) {
    let (mr, nr, keys, dh) = (sh.mr, sh.nr, sh.keys, sh.dh);
    for s0 in (0..rows).step_by(mr) {
        let sr = mr.min(rows - s0);
        let i0 = r0 + s0;
        let (strip, skip) = if i0 + sr >= mr {
            let from = i0 + sr - mr;
            (Strip { a: q.data[q.offset + from * q.rs..].as_ptr(), rs: q.rs, ps: 1 }, mr - sr)
        } else {
            let packed = pack_strip(q, abuf, i0..i0 + sr, 0, dh, mr);
            (Strip { a: packed.as_ptr(), rs: 1, ps: mr }, 0)
        };
        for p in 0..keys.div_ceil(nr) {
            let t = tile(s_ptr.wrapping_add(s0 * keys + p * nr), keys, sr, nr.min(keys - p * nr), false, skip);
            // SAFETY: the strip holds mr × dh floats (rows of q, or packed), the panel
            // dh × nr, and the tile lies inside the block's scores
            unsafe { kernel(&strip, kt_buf[p * dh * nr..].as_ptr(), dh, &t) };
        }
    }
}

/// The block's `rows` rows of out (at `out`, row stride `dh`): its softmaxed scores `s` (in
/// place when whole) times v's panels, k block by k block.
fn values_of_block(
    sh: &Shape,
    kernel: Kernel<f32>,
    s: &[f32],
    v_buf: &[f32],
    rows: usize,
    out: *mut f32,
    abuf: &mut [MaybeUninit<f32>],
) {
    let (mr, nv, keys, dh) = (sh.mr, sh.nv, sh.keys, sh.dh);
    let sm = MatRef { data: s, offset: 0, rs: keys, cs: 1 };
    for (kb, k0) in (0..keys).step_by(KC).enumerate() {
        let kc = KC.min(keys - k0);
        for s0 in (0..rows).step_by(mr) {
            let sr = mr.min(rows - s0);
            let (strip, skip) = if s0 + sr >= mr {
                let from = s0 + sr - mr;
                (Strip { a: s[from * keys + k0..].as_ptr(), rs: keys, ps: 1 }, mr - sr)
            } else {
                let packed = pack_strip(&sm, abuf, s0..s0 + sr, k0, kc, mr);
                (Strip { a: packed.as_ptr(), rs: 1, ps: mr }, 0)
            };
            for p in 0..dh.div_ceil(nv) {
                let t = tile(out.wrapping_add(s0 * dh + p * nv), dh, sr, nv.min(dh - p * nv), kb > 0, skip);
                // SAFETY: the strip holds mr × kc floats, the panel's rows k0.. hold
                // kc × nv, and the tile lies inside out (queries × dh, checked by the caller)
                unsafe { kernel(&strip, v_buf[p * keys * nv + k0 * nv..].as_ptr(), kc, &t) };
            }
        }
    }
}
