//! Branch-free `exp` and `erf` in f32, so the loops of the activations and the softmax
//! vectorise (libm's are scalar and took a fifth of a denoiser step).

/// ln 2 split in two: `n·LN2_HI` is exact for the n that occur.
pub const LN2_HI: f32 = 0.693_359_4;
pub const LN2_LO: f32 = -2.121_944_4e-4;
/// 1.5·2²³: adding and subtracting it rounds an f32 below 2²² to the nearest integer.
pub const ROUND: f32 = 12_582_912.0;
/// eˣ is 0 below this in the result's normal range, +∞ above the upper one.
pub const EXP_LO: f32 = -87.336_54;
pub const EXP_HI: f32 = 88.376_26;

/// eʳ's polynomial (Cephes' `expf`) as Estrin's three pairs `[c₁, c₀]` (each `c₁·r + c₀`): the
/// coefficients of r⁰…r⁵ in t, for eʳ = 1 + r + r²·t (the vector copies in the runtime use
/// these, so one place states them).
pub const EXP_PAIRS: [[f32; 2]; 3] =
    [[0.166_666_65, 0.5], [8.333_452e-3, 4.166_579_6e-2], [1.987_569_1e-4, 1.398_2e-3]];

/// eˣ: x = n·ln 2 + r with |r| ≤ ln 2 / 2, eʳ by the minimax polynomial of Cephes' `expf`
/// (in Estrin's form), 2ⁿ from the exponent bits. Within 2 ulp of the exact value on
/// [−87.33, 88.37] (checked against libm in the tests); 0 below, +∞ above, NaN for NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let xc = x.clamp(EXP_LO, EXP_HI);
    let shifted = xc * core::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    // n as an integer from the bits of n + 1.5·2²³ (its low mantissa bits): `n as i32` is a
    // saturating conversion, which LLVM takes out of the vector one lane at a time
    let ni = shifted.to_bits() as i32 - ROUND.to_bits() as i32;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // the polynomial in Estrin's form: three independent pairs and the powers r², r⁴, a chain
    // of 5 roundings where Horner's form has 10 (every lane's exponential is one such chain,
    // and a softmax row's keep the reorder buffer full)
    let r2 = r * r;
    let pair = |[c1, c0]: [f32; 2]| c1 * r + c0;
    let t = pair(EXP_PAIRS[0]) + r2 * pair(EXP_PAIRS[1]) + (r2 * r2) * pair(EXP_PAIRS[2]);
    let p = t * r2 + r + 1.0;
    let v = p * f32::from_bits(((ni + 127) << 23) as u32);
    if x < EXP_LO {
        0.0
    } else if x > EXP_HI {
        f32::INFINITY
    } else {
        v
    }
}

/// erf(x) by Abramowitz & Stegun 7.1.26 (absolute error ≤ 1.5e-7 in exact arithmetic,
/// ≤ 5e-7 evaluated in f32; the formula of PyTorch's vectorised CPU `erf`). For GELU, where
/// it is added to 1; not for tiny |x| where a relative error is wanted.
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = ((((1.061_405_4 * t - 1.453_152) * t + 1.421_413_8) * t - 0.284_496_74) * t + 0.254_829_6) * t;
    let y = 1.0 - poly * exp(-a * a);
    f32::from_bits(y.to_bits() | (x.to_bits() & 0x8000_0000))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f32, b: f64) -> f64 {
        let b32 = b as f32;
        let ulp = (f32::from_bits(b32.abs().to_bits() + 1) - b32.abs()) as f64;
        (a as f64 - b).abs() / ulp
    }

    #[test]
    fn exp_is_within_2_ulp_of_libm_in_f64() {
        let mut worst = 0.0f64;
        let mut x = EXP_LO;
        while x < EXP_HI {
            worst = worst.max(ulps(exp(x), libm::exp(x as f64)));
            x += 0.000_731;
        }
        assert!(worst <= 2.0, "worst {worst} ulp");
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
        assert_eq!(exp(0.0), 1.0);
    }

    #[test]
    fn erf_is_within_its_stated_bound() {
        let mut worst = 0.0f64;
        let mut x = -6.0f32;
        while x < 6.0 {
            worst = worst.max((erf(x) as f64 - libm::erf(x as f64)).abs());
            x += 0.000_37;
        }
        // measured 4.46e-7 (near x = 0, where the polynomial's terms cancel)
        assert!(worst <= 5e-7, "worst {worst:e}");
        assert_eq!(erf(-0.7), -erf(0.7));
        assert!(erf(f32::NAN).is_nan());
    }
}
