//! The portable noise source: xoshiro256++ seeded by SplitMix64, Gaussian values by
//! Box–Muller in f64 with the pure-Rust `libm` (no platform maths), so a seed gives the same
//! bits on every platform. `export/python/mofusion_ref/rng.py` is the same generator in Python.

/// Where a sampler gets its standard normal noise.
pub trait NoiseSource {
    /// Fill `out` with independent N(0, 1) values.
    fn fill_normal(&mut self, out: &mut [f32]);

    /// Move past the values [`NoiseSource::fill_normal`] would write into `out` and leave
    /// `out` zero: for a draw the sampler multiplies by zero (DDIM with η = 0), so the stream
    /// stays where the draw would have left it. The default draws them, then zeroes.
    fn skip_normal(&mut self, out: &mut [f32]) {
        self.fill_normal(out);
        out.fill(0.0);
    }

    /// [`NoiseSource::fill_normal`] where `used` is true; elsewhere any value (the stream
    /// moves as the full draw moves it). The default draws them all.
    fn fill_normal_where(&mut self, out: &mut [f32], used: &[bool]) {
        let _ = used;
        self.fill_normal(out);
    }
}

/// xoshiro256++ (Blackman & Vigna), 256 bits of state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// The state is four successive SplitMix64 outputs of `seed`.
    pub fn new(seed: u64) -> Rng {
        let mut sm = seed;
        Rng { s: [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)] }
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Two N(0, 1) values from two draws: u₁ ∈ (0, 1], u₂ ∈ [0, 1) of 53 bits each,
    /// r = √(−2 ln u₁), (r cos 2πu₂, r sin 2πu₂).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        let u1 = ((self.next_u64() >> 11) + 1) as f64 * SCALE;
        let u2 = (self.next_u64() >> 11) as f64 * SCALE;
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let theta = 2.0 * core::f64::consts::PI * u2;
        (r * libm::cos(theta), r * libm::sin(theta))
    }

    /// `pair` (one or two values) from [`Rng::normal_pair`].
    fn write_pair(&mut self, pair: &mut [f32]) {
        let (a, b) = self.normal_pair();
        pair[0] = a as f32;
        if let Some(x) = pair.get_mut(1) {
            *x = b as f32;
        }
    }

    /// The stream moved past one pair without its maths; `pair` zero.
    fn skip_pair(&mut self, pair: &mut [f32]) {
        self.next_u64();
        self.next_u64();
        pair.fill(0.0);
    }
}

impl NoiseSource for Rng {
    /// Values come in pairs; an odd-length fill drops the last pair's second value.
    fn fill_normal(&mut self, out: &mut [f32]) {
        out.chunks_mut(2).for_each(|pair| self.write_pair(pair));
    }

    /// The two draws of each pair without their logarithm, cosine and sine (which cost a
    /// few percent of a whole generation when made for nothing at every step).
    fn skip_normal(&mut self, out: &mut [f32]) {
        out.chunks_mut(2).for_each(|pair| self.skip_pair(pair));
    }

    /// Pairs with no used value are skipped as [`Rng::skip_normal`] skips them (zeros): the
    /// held frames of a window are a few of its values, and only they read the draw.
    fn fill_normal_where(&mut self, out: &mut [f32], used: &[bool]) {
        if used.len() != out.len() {
            return self.fill_normal(out);
        }
        for (pair, u) in out.chunks_mut(2).zip(used.chunks(2)) {
            if u.iter().any(|&u| u) {
                self.write_pair(pair);
            } else {
                self.skip_pair(pair);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skipping_leaves_the_stream_where_drawing_does() {
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        let (mut x, mut y) = ([1.0f32; 7], [1.0f32; 7]);
        a.fill_normal(&mut x);
        b.skip_normal(&mut y);
        assert_eq!(y, [0.0; 7]);
        let (mut x, mut y) = ([0.0f32; 4], [0.0f32; 4]);
        a.fill_normal(&mut x);
        b.fill_normal(&mut y);
        assert_eq!(x, y);
        assert_eq!(a, b);
    }

    #[test]
    fn a_partly_used_draw_gives_the_used_values_and_the_same_stream() {
        let (mut a, mut b) = (Rng::new(9), Rng::new(9));
        let used: [bool; 9] = core::array::from_fn(|i| i == 3 || i == 8);
        let (mut x, mut y) = ([0.0f32; 9], [0.0f32; 9]);
        a.fill_normal(&mut x);
        b.fill_normal_where(&mut y, &used);
        for i in 0..9 {
            if used[i] {
                assert_eq!(x[i].to_bits(), y[i].to_bits());
            }
        }
        assert_eq!(a, b);
    }

    #[test]
    fn splitmix_matches_its_published_first_output() {
        // SplitMix64 with state 0: first output 0xe220a8397b1dcdaf (Vigna's reference code).
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn normals_have_unit_moments() {
        let mut rng = Rng::new(7);
        let mut v = [0.0f32; 20000];
        rng.fill_normal(&mut v);
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.03, "mean {mean} var {var}");
    }
}
