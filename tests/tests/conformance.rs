//! Every `Compute` backend against the scalar reference on the same cases: strided views,
//! accumulate, k = 0, edge sizes, f32/f16/int8 weight matrices, chunked loops; and a whole
//! denoiser step whose bits must not depend on the thread count or the instruction set (the
//! trait's promise: a seed gives the same motion everywhere). Fast backends join `backends()`.
//!
//! The fast kernels fuse each multiply-add (one rounding, where the scalar loop rounds twice),
//! so against `Scalar` they agree within [`FUSED_NMSE`]; against [`fused`], this file's loop
//! in the order `gemm` documents (fused multiply-adds in k blocks of `KC`), they agree bit for
//! bit. int8 weights multiply activations quantised to 16 bits per row and k block
//! (`runtime/src/engine/gemm/int8/mod.rs`): against `Scalar` within [`INT8_NMSE`], against [`int8`], the
//! documented integer order, bit for bit.

use half::f16;
use mofusion_core::compute::{attention_head_unfused, AttentionHead};
use mofusion_core::nn::Activation;
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Context, MatMut, MatRef, NoProbe, Plan, Product, Scalar, Taps, Weight, WeightMat};
use mofusion_runtime::engine::gemm::int8::{MIN_MAX, QMAX};
use mofusion_runtime::engine::gemm::{Isa, KC};
use mofusion_runtime::{Backend, Model, Threaded};
use mofusion_tests::{nmse, reference_dir, Vectors};

/// Fused against separate roundings (measured: at most 3e-14 on these cases).
const FUSED_NMSE: f64 = 1e-12;

/// 16-bit activations against f32 ones, int8 weights, one product (measured: at most 2.3e-10
/// on these cases).
const INT8_NMSE: f64 = 1e-9;
/// The same over a whole denoiser step of the random int8 `tiny-text` (measured 9.5e-9; on
/// the shipped model ε̂'s NMSE against PyTorch moves from 4.575e-4 to 4.576e-4).
const Q16_STEP_NMSE: f64 = 1e-7;

/// Every instruction set this CPU has, on 1, 2 and 4 threads.
fn backends() -> Vec<(String, Threaded)> {
    let mut v = Vec::new();
    for isa in Isa::available() {
        for t in [1, 2, 4] {
            v.push((format!("{} ×{t}", isa.name()), Threaded::with_isa(t, isa).unwrap()));
        }
    }
    v
}

/// `C ← (C +) A·B` in the fast product's documented order: per element, for each k block
/// of `KC` a chain of `mul_add` from 0, times `scale[j]` when given, added to C in block
/// order (written, for the first block, unless `accumulate`).
fn fused(
    m: usize,
    k: usize,
    n: usize,
    a: impl Fn(usize, usize) -> f32,
    b: impl Fn(usize, usize) -> f32,
    scale: Option<&[f32]>,
    c: &mut [f32],
    at: impl Fn(usize, usize) -> usize,
    accumulate: bool,
) {
    for i in 0..m {
        for j in 0..n {
            let dst = &mut c[at(i, j)];
            if k == 0 && !accumulate {
                *dst = 0.0;
            }
            for (kb, k0) in (0..k).step_by(KC).enumerate() {
                let mut s = 0.0f32;
                for p in k0..(k0 + KC).min(k) {
                    s = a(i, p).mul_add(b(p, j), s);
                }
                let v = scale.map_or(s, |sc| s * sc[j]);
                *dst = if accumulate || kb > 0 { *dst + v } else { v };
            }
        }
    }
}

/// `C ← (C +) A·B` for int8 B in the int8 product's documented order: per element and k block
/// of `KC`, row i's block of A quantised (`round_ties_even(x · QMAX / max|x|)`; zeros below
/// `MIN_MAX`), the exact
/// integer sum with B's int8 values, `v = (f32(sum) · scale[j]) · (max|x| / QMAX)`, added to
/// C in block order (written, for the first block, unless `accumulate`).
fn int8(
    m: usize,
    k: usize,
    n: usize,
    a: impl Fn(usize, usize) -> f32,
    q: impl Fn(usize, usize) -> i8,
    scale: &[f32],
    c: &mut [f32],
    accumulate: bool,
) {
    for i in 0..m {
        for j in 0..n {
            let dst = &mut c[i * n + j];
            if k == 0 && !accumulate {
                *dst = 0.0;
            }
            for (kb, k0) in (0..k).step_by(KC).enumerate() {
                let block = k0..(k0 + KC).min(k);
                let amax = block.clone().fold(0.0f32, |s, p| s.max(a(i, p).abs()));
                let (inv, sa) = if amax >= MIN_MAX { (QMAX / amax, amax / QMAX) } else { (0.0, 0.0) };
                let sum: i64 =
                    block.map(|p| ((a(i, p) * inv).round_ties_even().clamp(-QMAX, QMAX) as i64) * q(p, j) as i64).sum();
                let v = (sum as f32 * scale[j]) * sa;
                *dst = if accumulate || kb > 0 { *dst + v } else { v };
            }
        }
    }
}

/// Deterministic values in [−1, 1).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// One product case: A read through `(a_rs, a_cs)` at an offset, B likewise, C with row
/// stride `c_rs` and column stride `c_cs` (the transposed layouts the layers use).
#[derive(Clone, Copy, Debug)]
struct Case {
    m: usize,
    k: usize,
    n: usize,
    a_t: bool,
    b_t: bool,
    c_t: bool,
    accumulate: bool,
}

fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    // m = 1, 3, 4, 15 take the short AVX-512 tile (15: one strip of A in place, one packed)
    let sizes = [
        (1, 1, 1),
        (3, 5, 2),
        (17, 33, 9),
        (65, 0, 20),
        (4, 7, 16),
        (120, 63, 8),
        (70, 300, 40),
        (304, 256, 33),
        (15, 40, 70),
        // strips of two heights where they cover the rows exactly (AVX2: 38 = 3 × 6 + 4 × 5,
        // 16 = 6 + 2 × 5 over two k blocks; AVX-512: 20 = 12 + 8)
        (38, 70, 50),
        (16, 300, 17),
        (20, 9, 64),
        // two threads' row bands: 30 rows as 15 + 15 in strips of 5 (AVX2), 304 as 156 + 148
        // (each band more than one row block)
        (30, 64, 40),
    ];
    for (i, &(m, k, n)) in sizes.iter().enumerate() {
        for flags in 0..4u32 {
            let (a_t, b_t) = (flags & 1 == 1, flags & 2 == 2);
            v.push(Case { m, k, n, a_t, b_t, c_t: i % 3 == 1, accumulate: (i + flags as usize).is_multiple_of(2) });
        }
    }
    v
}

/// The buffers of `case` (A, B, C, each with 3 values before and 1 after the view) and the
/// strides the case reads them through: `(a, b, c, (a_rs, a_cs), (b_rs, b_cs), (c_rs, c_cs))`.
#[allow(clippy::type_complexity)]
fn buffers(c: Case, seed: u64) -> (Vec<f32>, Vec<f32>, Vec<f32>, (usize, usize), (usize, usize), (usize, usize)) {
    let a = values(PAD + c.m * c.k + 1, seed);
    let b = values(PAD + c.k * c.n + 1, seed + 1);
    let out = values(PAD + c.m * c.n + 1, seed + 2);
    let a_s = if c.a_t { (1, c.m) } else { (c.k, 1) };
    let b_s = if c.b_t { (1, c.k) } else { (c.n, 1) };
    let c_s = if c.c_t { (1, c.m) } else { (c.n, 1) };
    (a, b, out, a_s, b_s, c_s)
}

const PAD: usize = 3;

/// Run `case` on `cx` with f32 B; returns C (its whole buffer, padding included).
fn product(cx: &dyn Compute, c: Case, seed: u64) -> Vec<f32> {
    let (a, b, mut out, (a_rs, a_cs), (b_rs, b_cs), (c_rs, c_cs)) = buffers(c, seed);
    cx.gemm(
        Product::new(
            c.m,
            c.k,
            c.n,
            MatRef { data: &a, offset: PAD, rs: a_rs, cs: a_cs },
            MatRef { data: &b, offset: PAD, rs: b_rs, cs: b_cs },
            MatMut { data: &mut out, offset: PAD, rs: c_rs, cs: c_cs },
        )
        .accumulate(c.accumulate),
    );
    out
}

/// `case` by [`fused`], on the same buffers as [`product`].
fn fused_product(c: Case, seed: u64) -> Vec<f32> {
    let (a, b, mut out, (a_rs, a_cs), (b_rs, b_cs), (c_rs, c_cs)) = buffers(c, seed);
    fused(
        c.m,
        c.k,
        c.n,
        |i, p| a[PAD + i * a_rs + p * a_cs],
        |p, j| b[PAD + p * b_rs + j * b_cs],
        None,
        &mut out,
        |i, j| PAD + i * c_rs + j * c_cs,
        c.accumulate,
    );
    out
}

#[test]
fn products_match_the_scalar_reference() {
    for (name, cx) in backends() {
        for (i, c) in cases().into_iter().enumerate() {
            let want = product(&Scalar, c, i as u64);
            let got = product(&cx, c, i as u64);
            // the first 3 and the last value lie outside C and must be untouched
            assert_eq!(&got[..3], &want[..3], "{name} {c:?}: wrote before C");
            assert_eq!(got.last(), want.last(), "{name} {c:?}: wrote after C");
            assert_eq!(got, fused_product(c, i as u64), "{name} {c:?}: not the documented order's bits");
            let e = nmse(&got, &want);
            assert!(e <= FUSED_NMSE, "{name} {c:?}: NMSE {e:.3e} against the scalar loop");
        }
    }
}

/// A backend's attention head (the threaded one runs it in blocks of queries, with v in
/// narrow panels for heads of 8 or 16) against the same backend's three calls one after
/// another: the same bits; against the scalar reference within [`FUSED_NMSE`]. Shapes of the
/// `small` model at 304 frames and 317 tokens (self- and cross-attention), a head too big for
/// its scratch, short strips, and a causal softmax (which takes the three calls).
#[test]
fn attention_heads_give_the_bits_of_their_three_calls() {
    let shapes = [(304, 319, 8), (152, 319, 16), (76, 60, 32), (38, 319, 64), (15, 15, 64), (13, 7, 8), (20, 20, 8)];
    for (name, cx) in backends() {
        for (case, &(queries, keys, dh)) in shapes.iter().enumerate() {
            let width = 2 * dh;
            let (q, k, v) = (values(queries * width, 1), values(keys * width, 2), values(keys * width, 3));
            let mut bias = vec![0.0f32; keys];
            bias[keys / 2] = f32::NEG_INFINITY;
            let causal = case == shapes.len() - 1;
            let softmax = Activation::Softmax { keys, scale: 0.35, key_bias: Some(&bias), causal };
            // head 1 of 2: every view strided and offset
            fn view(d: &[f32], dh: usize) -> MatRef<'_> {
                MatRef { data: d, offset: dh, rs: 2 * dh, cs: 1 }
            }
            let head = AttentionHead { q: view(&q, dh), k: view(&k, dh), v: view(&v, dh), queries, keys, dh, softmax };
            let run = |f: &dyn Fn(&mut [f32], &mut [f32])| {
                let (mut scores, mut out) = (values(queries * keys, 4), values(queries * dh, 5));
                f(&mut scores, &mut out);
                out
            };
            let fast = run(&|s, o| cx.attention_head(head, s, o));
            let three = run(&|s, o| attention_head_unfused(&cx, head, s, o));
            let scalar = run(&|s, o| Scalar.attention_head(head, s, o));
            let differ = fast.iter().zip(&three).position(|(a, b)| a.to_bits() != b.to_bits());
            assert_eq!(differ, None, "{name} {queries}×{keys}×{dh}: not the three calls' bits");
            let e = nmse(&fast, &scalar);
            assert!(e <= FUSED_NMSE, "{name} {queries}×{keys}×{dh}: NMSE {e:.3e} against the scalar reference");
        }
    }
}

#[test]
fn weight_products_of_every_type_match_the_scalar_reference() {
    // one odd k block and three (k = 640: a conv of 128 channels × 5 taps); 15 rows on 2
    // threads: uneven bands of strips, so the threads split the columns (int8: each quantises
    // every row); 30 rows: bands of 15 in strips of the shorter tile (AVX2)
    let mut worst_q16 = 0.0f64;
    for (m, k, n) in [(37, 33, 21), (70, 640, 40), (15, 320, 64), (30, 320, 40)] {
        let x = values(m * k, 7);
        let w32 = values(n * k, 8); // a Linear weight [out = n, in = k]: B(p, j) = w[j·k + p]
        let w16: Vec<f16> = w32.iter().map(|&v| f16::from_f32(v)).collect();
        let q: Vec<i8> = w32.iter().map(|&v| (v * 127.0).round() as i8).collect();
        let scale: Vec<f32> = (0..n).map(|j| 0.01 + j as f32 * 1e-3).collect();
        let weights = [Weight::F32(&w32), Weight::F16(&w16), Weight::I8 { q: &q, scale: &scale }];
        for (name, cx) in backends() {
            for w in weights {
                for accumulate in [false, true] {
                    let b = WeightMat::new(w, 0, 1, k);
                    let run = |cx: &dyn Compute| {
                        let mut c = values(m * n, 9);
                        cx.gemm_weight(
                            Product::new(m, k, n, MatRef::rows(&x, k), b, MatMut::rows(&mut c, n))
                                .accumulate(accumulate),
                        );
                        c
                    };
                    let (got, want) = (run(&cx), run(&Scalar));
                    let what = format!("{name}, {} weights, k {k}, accumulate {accumulate}", w.dtype());
                    let mut oracle = values(m * n, 9);
                    let (xa, at) = (|i: usize, p: usize| x[i * k + p], |i: usize, j: usize| i * n + j);
                    let bound = match w {
                        Weight::F32(d) => {
                            fused(m, k, n, xa, |p, j| d[j * k + p], None, &mut oracle, at, accumulate);
                            FUSED_NMSE
                        }
                        Weight::F16(d) => {
                            fused(m, k, n, xa, |p, j| d[j * k + p].to_f32(), None, &mut oracle, at, accumulate);
                            FUSED_NMSE
                        }
                        Weight::I8 { q, scale } => {
                            int8(m, k, n, xa, |p, j| q[j * k + p], scale, &mut oracle, accumulate);
                            INT8_NMSE
                        }
                    };
                    assert_eq!(got, oracle, "{what}: not the documented order's bits");
                    let e = nmse(&got, &want);
                    assert!(e <= bound, "{what}: NMSE {e:.3e} against the scalar loop");
                    if bound == INT8_NMSE {
                        worst_q16 = worst_q16.max(e);
                    }
                }
            }
        }
    }
    println!("int8 weights × 16-bit activations against the scalar loop: worst NMSE {worst_q16:.2e}");
}

/// A product with a bias (a Linear's) on every backend, B packed per use and packed at load,
/// every weight type, one and three k blocks and k = 0, with and without accumulate: the bits
/// of the same product followed by the bias pass (`add_bias`, the trait's default), which the
/// kernels fold into their last write of C (seen failing with the bias added on every k block,
/// and with it added to C before the product).
#[test]
fn a_product_with_a_bias_has_the_bits_of_the_product_then_the_bias() {
    use mofusion_core::compute::add_bias;
    use mofusion_runtime::engine::gemm::{gemm_packed, Packed};
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    for (m, k, n) in [(15, 256, 40), (38, 640, 33), (1, 0, 17), (120, 70, 64)] {
        let x = values(m * k, 7);
        let w32 = values(n * k, 8);
        let w16: Vec<f16> = w32.iter().map(|&v| f16::from_f32(v)).collect();
        let q: Vec<i8> = w32.iter().map(|&v| (v * 127.0).round() as i8).collect();
        let scale: Vec<f32> = (0..n).map(|j| 0.01 + j as f32 * 1e-3).collect();
        let bias = values(n, 10);
        for (name, cx) in backends() {
            for w in [Weight::F32(&w32), Weight::F16(&w16), Weight::I8 { q: &q, scale: &scale }] {
                for accumulate in [false, true] {
                    let b = WeightMat::new(w, 0, 1, k);
                    let what = format!("{name}, {} weights, {m}×{k}×{n}, accumulate {accumulate}", w.dtype());
                    let mut want = values(m * n, 9);
                    let a = MatRef::rows(&x, k);
                    cx.gemm_weight(Product::new(m, k, n, a, b, MatMut::rows(&mut want, n)).accumulate(accumulate));
                    add_bias(m, n, &bias, MatMut::rows(&mut want, n));
                    let mut got = values(m * n, 9);
                    let c = MatMut::rows(&mut got, n);
                    cx.gemm_weight(Product::new(m, k, n, a, b, c).accumulate(accumulate).bias(Some(&bias)));
                    assert!(bits(&got) == bits(&want), "{what}: not the bits of the product then the bias");
                    let packed = Packed::new(cx.isa(), &b, k, n);
                    let mut got = values(m * n, 9);
                    let c = MatMut::rows(&mut got, n);
                    gemm_packed(
                        cx.pool(),
                        Product::new(m, k, n, a, &packed, c).accumulate(accumulate).bias(Some(&bias)),
                    );
                    assert!(
                        bits(&got) == bits(&want),
                        "{what}, packed at load: not the bits of the product then the bias"
                    );
                }
            }
        }
    }
}

#[test]
fn chunked_loops_cover_every_chunk_once() {
    for (name, cx) in backends() {
        for (len, chunk) in [(0, 4), (1, 4), (10, 4), (1000, 7), (64, 64), (5, 0)] {
            let mut d = vec![0.0f32; len];
            cx.for_each_chunk(&mut d, chunk, &|i, c| c.iter_mut().for_each(|x| *x += i as f32 + 1.0));
            let want: Vec<f32> = (0..len).map(|j| (j / chunk.max(1)) as f32 + 1.0).collect();
            assert_eq!(d, want, "{name}: len {len}, chunk {chunk}");
        }
    }
}

#[test]
fn a_denoiser_step_has_the_same_bits_on_every_thread_count_and_instruction_set() {
    use mofusion_export::convert::WeightType;
    use mofusion_export::quantise::Quantisation;
    let dir = reference_dir();
    let text = std::fs::read(dir.join("tiny-text.safetensors")).unwrap();
    let mut models: Vec<(String, Model, f64)> = ["none", "audio", "text"]
        .into_iter()
        .map(|kind| (kind.to_string(), Model::load(dir.join(format!("tiny-{kind}.safetensors"))).unwrap(), FUSED_NMSE))
        .collect();
    for (wt, bound) in [(WeightType::F16, FUSED_NMSE), (WeightType::Int8, Q16_STEP_NMSE)] {
        let bytes = mofusion_export::requantise::requantise(&text, &Quantisation::plain(wt)).unwrap();
        models.push((format!("text, {}", wt.as_str()), Model::from_bytes(&bytes).unwrap(), bound));
    }
    for (label, model, bound) in models {
        let kind = label.split(',').next().unwrap();
        let v = Vectors::read(&dir.join(format!("tiny-{kind}-304.safetensors"))).unwrap();
        let cfg = model.core_config();
        let unet = model.unet().unwrap();
        let (frames, tokens) = (v.shape("input.x_t")[0], v.shape("input.context")[0]);
        let mask: Vec<bool> = v.get("input.mask").iter().map(|&m| m != 0.0).collect();
        let step = |cx: &dyn Compute| {
            let plan = Plan::new(cfg, frames, tokens).unwrap();
            let mut buf = vec![0.0f32; plan.floats];
            let mut ws = Workspace::new(plan, &mut buf).unwrap();
            let context = (tokens > 0).then(|| Context { features: v.get("input.context"), tokens, mask: Some(&mask) });
            unet.set_context(cx, &mut ws, context, &mut NoProbe).unwrap();
            let mut out = vec![0.0f32; frames * cfg.channels];
            unet.denoise(cx, &mut ws, v.get("input.x_t"), frames, 500, &mut out, &mut NoProbe).unwrap();
            out
        };
        let reference = step(&Scalar);
        let mut runs: Vec<(String, Vec<f32>)> = Vec::new();
        for (name, cx) in backends() {
            runs.push((name.clone(), step(&cx)));
            // with the model's weights packed for that set's kernels once, as a generator has them
            runs.push((format!("{name}, packed"), step(&*cx.for_model(&model))));
        }
        let packed = mofusion_runtime::generate::packs_for(&model, Isa::detect()).len();
        assert!(packed > 10, "tiny-{label}: only {packed} matrices packed");
        for (name, out) in &runs {
            assert_eq!(out, &runs[0].1, "tiny-{label}: {name} differs from {} in its bits", runs[0].0);
            let e = nmse(out, &reference);
            assert!(e <= bound, "tiny-{label}: {name} vs scalar NMSE {e:.3e}");
        }
        println!("tiny-{label}: a step vs scalar, NMSE {:.2e}", nmse(&runs[0].1, &reference));
    }
}

#[test]
fn a_sum_of_products_has_the_bits_of_its_products_one_after_another() {
    // a 5-tap convolution's terms over 304 rows (more than one row block) and over 15 (the
    // short tile), rows clipped at both ends as padding clips them, for each weight type; int8
    // with k ≤ 256 takes the input quantised once for all taps, k = 320 the per-term path
    // (15 and 38 rows on 2 threads: uneven bands of strips, so the threads split the columns)
    for (rows, k, n) in [(304, 96, 40), (15, 256, 70), (15, 320, 33), (38, 64, 128)] {
        taps_case(rows, k, n);
    }
}

fn taps_case(rows: usize, k: usize, n: usize) {
    use mofusion_core::compute::Term;
    let taps = 5;
    let x = values((rows + 4) * k, 11);
    let w32 = values(n * k * taps, 12);
    let w16: Vec<f16> = w32.iter().map(|&v| f16::from_f32(v)).collect();
    let q: Vec<i8> = w32.iter().map(|&v| (v * 127.0).round() as i8).collect();
    let scale: Vec<f32> = (0..n).map(|j| 0.01 + j as f32 * 1e-3).collect();
    let bias = values(n, 14);
    for w in [Weight::F32(&w32), Weight::F16(&w16), Weight::I8 { q: &q, scale: &scale }] {
        let terms: Vec<Term> = (0..taps)
            .map(|tap| {
                let (lo, hi) = (2usize.saturating_sub(tap), (rows + 2 - tap).min(rows));
                Term {
                    m: hi - lo,
                    a: MatRef { data: &x, offset: (lo + tap) * k, rs: k, cs: 1 },
                    b: WeightMat::new(w, tap, taps, k * taps),
                    c_row0: lo,
                }
            })
            .collect();
        for (name, cx) in backends() {
            let mut one_by_one = values(rows * n, 13);
            for t in &terms {
                let c = MatMut { data: &mut one_by_one, offset: t.c_row0 * n, rs: n, cs: 1 };
                cx.gemm_weight(Product::new(t.m, k, n, t.a, t.b, c).accumulate(true));
            }
            let mut summed = values(rows * n, 13);
            cx.gemm_taps(Taps { k, n, terms: &terms, c: &mut summed, accumulate: true, bias: None });
            assert_eq!(summed, one_by_one, "{name}, {} weights, {rows}×{k}×{n}", w.dtype());
            // with the convolution's bias set (or added) first: by each task for its part of C,
            // the bits of the bias pass and then the sum; with no term, the bias alone
            for (accumulate, terms) in [(false, &terms[..]), (true, &terms[..]), (false, &terms[..0])] {
                let mut want = values(rows * n, 13);
                mofusion_core::compute::set_bias_rows(&bias, accumulate, &mut want);
                cx.gemm_taps(Taps { k, n, terms, c: &mut want, accumulate: true, bias: None });
                let mut got = values(rows * n, 13);
                cx.gemm_taps(Taps { k, n, terms, c: &mut got, accumulate, bias: Some(&bias) });
                let what = format!(
                    "{name}, {} weights, {rows}×{k}×{n}, {} terms, accumulate {accumulate}",
                    w.dtype(),
                    terms.len()
                );
                assert!(
                    got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{what}: not the bits of the bias, then the sum"
                );
            }
            // no bias and no accumulating: the sum into zeros, whatever C held
            let mut want = vec![0.0f32; rows * n];
            cx.gemm_taps(Taps { k, n, terms: &terms, c: &mut want, accumulate: true, bias: None });
            let mut got = values(rows * n, 13);
            cx.gemm_taps(Taps { k, n, terms: &terms, c: &mut got, accumulate: false, bias: None });
            assert!(
                got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{name}, {} weights: taps over a zeroed C",
                w.dtype()
            );
        }
    }
}
