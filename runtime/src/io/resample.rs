//! The resampler of `mofusion_core::audio::resample` with its kernel tabulated: for `from` →
//! `to` Hz reduced to `down` → `up`, output j lies at input j·down/up, whose fraction is one of
//! `up` phases, so the kernel is evaluated once per (phase, tap) instead of once per (output,
//! tap). Products in f32, eight partial sums; the core's exact evaluation (f64) is the
//! reference it is tested against. Rates whose table would be too large fall back to it.

use mofusion_core::audio::resample::{polyphase_table, resampled_len, valid_len, PolyphaseShape};

/// Most phases × taps tabulated (16 MB of f32).
pub const MAX_TABLE: usize = 4 << 20;

/// Tables made at build time (`build.rs`): little-endian f32, `[up, taps]`.
const BUILT_IN: [(u32, u32, &[u8]); 3] = [
    (11_025, 16_000, include_bytes!(concat!(env!("OUT_DIR"), "/resample-11025-16000.f32"))),
    (22_050, 16_000, include_bytes!(concat!(env!("OUT_DIR"), "/resample-22050-16000.f32"))),
    (44_100, 16_000, include_bytes!(concat!(env!("OUT_DIR"), "/resample-44100-16000.f32"))),
];

/// A tabulated `from` → `to` resampler.
pub struct Polyphase {
    from: u32,
    to: u32,
    up: usize,
    down: usize,
    /// The first tap's offset from ⌊t⌋, and taps per phase.
    k0: isize,
    taps: usize,
    /// `[up, taps]`: table[p·taps + k] = kernel(p/up − (k0 + k)).
    table: Vec<f32>,
}

impl Polyphase {
    /// `None` when the rates need more than [`MAX_TABLE`] entries (use the core's resampler).
    pub fn new(from: u32, to: u32) -> Option<Polyphase> {
        let shape = PolyphaseShape::new(from, to)?;
        let entries = shape.entries()?;
        if entries > MAX_TABLE {
            return None;
        }
        let table = match BUILT_IN.iter().find(|(f, t, _)| (*f, *t) == (from, to)) {
            Some((_, _, bytes)) => {
                bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
            }
            None => {
                let mut table = vec![0.0f32; entries];
                polyphase_table(from, to, &shape, &mut table).ok()?;
                table
            }
        };
        debug_assert_eq!(table.len(), entries);
        let PolyphaseShape { up, down, k0, taps } = shape;
        Some(Polyphase { from, to, up, down, k0, taps, table })
    }

    /// Bytes of the table.
    pub fn bytes(&self) -> usize {
        4 * self.table.len()
    }

    /// Resample `x` into `out` (exactly `resampled_len(x.len(), from, to)` long).
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        assert_eq!(out.len(), resampled_len(x.len(), self.from, self.to), "resampled output length");
        let n = x.len() as isize;
        let valid = valid_len(x.len(), self.from, self.to);
        for (j, y) in out.iter_mut().enumerate() {
            if j >= valid {
                *y = 0.0;
                continue;
            }
            let pos = j as u128 * self.down as u128;
            let (base, p) = ((pos / self.up as u128) as isize, (pos % self.up as u128) as usize);
            let row = &self.table[p * self.taps..(p + 1) * self.taps];
            // taps inside the signal
            let first = (base + self.k0).max(0);
            let last = (base + self.k0 + self.taps as isize).min(n);
            if first >= last {
                *y = 0.0;
                continue;
            }
            let xs = &x[first as usize..last as usize];
            let ws = &row[(first - base - self.k0) as usize..][..xs.len()];
            let mut acc = [0.0f32; 8];
            let (xc, wc) = (xs.chunks_exact(8), ws.chunks_exact(8));
            let (xr, wr) = (xc.remainder(), wc.remainder());
            for (a, b) in xc.zip(wc) {
                for l in 0..8 {
                    acc[l] += a[l] * b[l];
                }
            }
            let tail: f32 = xr.iter().zip(wr).map(|(a, b)| a * b).sum();
            *y = acc.iter().sum::<f32>() + tail;
        }
    }
}

/// Resample `x` from `from` to `to` Hz: tabulated when it can be, else the core's exact loop.
pub fn resample(x: &[f32], from: u32, to: u32) -> Result<Vec<f32>, mofusion_core::Error> {
    let mut out = vec![0.0f32; resampled_len(x.len(), from, to)];
    if from == to {
        out.copy_from_slice(x);
        return Ok(out);
    }
    match Polyphase::new(from, to) {
        Some(r) => r.run(x, &mut out),
        None => mofusion_core::audio::resample(x, from, to, &mut out)?,
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_tables_are_the_ones_made_at_run_time() {
        for (from, to, bytes) in BUILT_IN {
            let shape = PolyphaseShape::new(from, to).unwrap();
            let mut table = vec![0.0f32; shape.entries().unwrap()];
            polyphase_table(from, to, &shape, &mut table).unwrap();
            let built: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            assert_eq!(built.len(), table.len(), "{from} → {to}");
            assert!(built.iter().zip(&table).all(|(a, b)| a.to_bits() == b.to_bits()), "{from} → {to}");
        }
    }

    #[test]
    fn the_table_gives_the_exact_resampler_s_samples() {
        let x: Vec<f32> =
            (0..20_000).map(|i| (i as f32 * 0.731).sin() * 0.5 + (i as f32 * 0.0123).cos() * 0.4).collect();
        for from in [44_100u32, 11_025, 22_050, 48_000, 8_000, 96_000] {
            let mut want = vec![0.0f32; resampled_len(x.len(), from, 16_000)];
            mofusion_core::audio::resample(&x, from, 16_000, &mut want).unwrap();
            let got = resample(&x, from, 16_000).unwrap();
            assert_eq!(got.len(), want.len());
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(worst < 2e-5, "{from} Hz: max |Δ| {worst:e}");
        }
        // a rate pair whose table would be too large goes the exact way
        assert!(Polyphase::new(44_100, 16_001).is_none());
        assert_eq!(resample(&x[..1000], 44_100, 16_001).unwrap().len(), resampled_len(1000, 44_100, 16_001));
    }
}
