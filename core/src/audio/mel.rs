//! A streaming log-mel spectrogram equal to
//! `ln(max(librosa.feature.melspectrogram(y, sr, n_fft, hop_length, n_mels, fmin, fmax), floor))`
//! with librosa's defaults for the rest: centred frames with zero padding, a periodic Hann
//! window, power 2, the Slaney mel scale and Slaney area normalisation. Feeding the samples in
//! chunks of any size gives the same frames as the whole clip at once.

use super::fft::{fft, twiddles};
use crate::error::Error;
#[cfg(feature = "serde")]
use serde::{Deserialize, Serialize};

/// The largest FFT and mel count the fixed buffers hold.
pub const MAX_FFT: usize = 2048;
pub const MAX_MELS: usize = 128;

/// The periodic Hann window (`audio.window`), the only one implemented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
pub enum Window {
    Hann,
}

/// Zero padding of the centred frames (`audio.pad_mode`), the only mode implemented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
pub enum PadMode {
    Constant,
}

/// Slaney's mel scale and area normalisation (`audio.mel_scale`, `audio.mel_norm`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
pub enum Slaney {
    Slaney,
}

/// `audio.log`: `ln(max(x, FLOOR))`, the natural log of the power clamped at a floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogFloor(pub f64);

#[cfg(feature = "serde")]
impl Serialize for LogFloor {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("ln(max(x, {:e}))", self.0))
    }
}

#[cfg(feature = "serde")]
impl<'de> Deserialize<'de> for LogFloor {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl serde::de::Visitor<'_> for Visit {
            type Value = LogFloor;
            fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
                f.write_str("`ln(max(x, FLOOR))` with a positive number FLOOR")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<LogFloor, E> {
                v.strip_prefix("ln(max(x,")
                    .and_then(|r| r.strip_suffix("))"))
                    .and_then(|r| r.trim().parse::<f64>().ok())
                    .filter(|f| *f > 0.0 && f.is_finite())
                    .map(LogFloor)
                    .ok_or_else(|| E::invalid_value(serde::de::Unexpected::Str(v), &self))
            }
        }
        d.deserialize_str(Visit)
    }
}

/// The log-mel front end (librosa `feature.melspectrogram` settings), the `audio` part of a
/// model config. Fields that name a choice the front end does not implement (another window,
/// uncentred frames, a power other than 2, …) are refused by name, not ignored.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct MelConfig {
    pub sample_rate: u32,
    pub n_mels: usize,
    /// Window length, a power of two ≤ [`MAX_FFT`].
    pub n_fft: usize,
    pub hop: usize,
    pub fmin: f64,
    pub fmax: f64,
    pub window: Window,
    /// Centred frames (n_fft / 2 padding each side); must be true.
    pub center: bool,
    pub pad_mode: PadMode,
    /// |STFT|^power; must be 2.
    pub power: f64,
    pub mel_scale: Slaney,
    pub mel_norm: Slaney,
    /// Powers below the floor are clamped before the natural log.
    pub log: LogFloor,
}

impl MelConfig {
    /// The front end of `docs/MODEL.md`: 16 kHz, n_fft 2048, hop 512, 80 bands over 0–8 kHz.
    pub const MOFUSION: MelConfig = MelConfig {
        sample_rate: 16000,
        n_mels: 80,
        n_fft: 2048,
        hop: 512,
        fmin: 0.0,
        fmax: 8000.0,
        window: Window::Hann,
        center: true,
        pad_mode: PadMode::Constant,
        power: 2.0,
        mel_scale: Slaney::Slaney,
        mel_norm: Slaney::Slaney,
        log: LogFloor(1e-10),
    };

    /// Powers below this are clamped before the natural log.
    pub fn floor(&self) -> f64 {
        self.log.0
    }

    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason, value: f64| Err(Error::Config { field, reason, value });
        if !self.n_fft.is_power_of_two() || self.n_fft < 16 || self.n_fft > MAX_FFT {
            return bad("audio.n_fft", "must be a power of two in 16..=2048", self.n_fft as f64);
        }
        if self.hop == 0 || self.hop > self.n_fft {
            return bad("audio.hop", "must be in 1..=n_fft", self.hop as f64);
        }
        if self.n_mels == 0 || self.n_mels > MAX_MELS {
            return bad("audio.n_mels", "must be in 1..=128", self.n_mels as f64);
        }
        if !(8000..=192_000).contains(&self.sample_rate) {
            return bad("audio.sample_rate", "must be in 8000..=192000 Hz", self.sample_rate as f64);
        }
        let nyquist = self.sample_rate as f64 / 2.0;
        if !(self.fmin >= 0.0 && self.fmin < self.fmax && self.fmax <= nyquist) {
            return bad("audio.fmax", "need 0 ≤ fmin < fmax ≤ sample_rate / 2", self.fmax);
        }
        if !self.center {
            return bad("audio.center", "only centred frames (true) are implemented", 0.0);
        }
        if self.power != 2.0 {
            return bad("audio.power", "only the power spectrum (2) is implemented", self.power);
        }
        let floor = self.floor();
        if !(floor > 0.0 && floor.is_finite()) {
            return bad("audio.log", "the floor must be positive", floor);
        }
        Ok(())
    }

    /// Frames librosa gives for `samples` samples: 1 + ⌊samples / hop⌋.
    pub fn frames(&self, samples: usize) -> usize {
        1 + samples / self.hop
    }
}

const F_SP: f64 = 200.0 / 3.0;
const MIN_LOG_HZ: f64 = 1000.0;
const MIN_LOG_MEL: f64 = MIN_LOG_HZ / F_SP;

fn log_step() -> f64 {
    libm::log(6.4) / 27.0
}

/// Hz → mel on the Slaney scale (linear to 1 kHz, logarithmic above), as librosa's default.
pub fn hz_to_mel(hz: f64) -> f64 {
    if hz >= MIN_LOG_HZ {
        MIN_LOG_MEL + libm::log(hz / MIN_LOG_HZ) / log_step()
    } else {
        hz / F_SP
    }
}

pub fn mel_to_hz(mel: f64) -> f64 {
    if mel >= MIN_LOG_MEL {
        MIN_LOG_HZ * libm::exp(log_step() * (mel - MIN_LOG_MEL))
    } else {
        F_SP * mel
    }
}

/// The streaming log-mel state: fixed buffers, no allocation.
pub struct LogMel {
    cfg: MelConfig,
    window: [f64; MAX_FFT],
    twiddles: [(f64, f64); MAX_FFT / 2],
    /// Band edges in Hz (n_mels + 2 points).
    edges: [f64; MAX_MELS + 2],
    /// The last n_fft samples, indexed by absolute sample number mod n_fft.
    ring: [f32; MAX_FFT],
    received: usize,
    next_frame: usize,
    re: [f64; MAX_FFT],
    im: [f64; MAX_FFT],
    out: [f32; MAX_MELS],
    /// The f32 path ([`LogMel::new_f32`]): the window, each bin's first band (or
    /// [`NO_BAND`]) and its weights in that band and the next, a frame buffer, the power.
    #[cfg(feature = "f32-fft")]
    f32: Option<F32Tables>,
}

/// A bin in no band.
#[cfg(feature = "f32-fft")]
const NO_BAND: u8 = u8::MAX;

#[cfg(feature = "f32-fft")]
struct F32Tables {
    window: [f32; MAX_FFT],
    band: [u8; MAX_FFT / 2 + 1],
    weights: [[f32; 2]; MAX_FFT / 2 + 1],
    frame: [f32; MAX_FFT],
    power: [f32; MAX_FFT / 2 + 1],
    energy: [f32; MAX_MELS],
}

impl LogMel {
    pub fn new(cfg: MelConfig) -> Result<LogMel, Error> {
        cfg.validate()?;
        let n = cfg.n_fft;
        let mut s = LogMel {
            cfg,
            window: [0.0; MAX_FFT],
            twiddles: [(0.0, 0.0); MAX_FFT / 2],
            edges: [0.0; MAX_MELS + 2],
            ring: [0.0; MAX_FFT],
            received: 0,
            next_frame: 0,
            re: [0.0; MAX_FFT],
            im: [0.0; MAX_FFT],
            out: [0.0; MAX_MELS],
            #[cfg(feature = "f32-fft")]
            f32: None,
        };
        for (i, w) in s.window[..n].iter_mut().enumerate() {
            // periodic Hann (scipy.signal.get_window('hann', n, fftbins=True))
            *w = 0.5 - 0.5 * libm::cos(2.0 * core::f64::consts::PI * i as f64 / n as f64);
        }
        twiddles(n, &mut s.twiddles);
        let (lo, hi) = (hz_to_mel(cfg.fmin), hz_to_mel(cfg.fmax));
        let points = cfg.n_mels + 2;
        for (i, e) in s.edges[..points].iter_mut().enumerate() {
            *e = mel_to_hz(lo + (hi - lo) * i as f64 / (points - 1) as f64);
        }
        Ok(s)
    }

    /// [`LogMel::new`] computing each frame in f32 only (the window, `microfft`'s STFT, the
    /// power, the mel bands and the log): for targets without f64 hardware. The tables are
    /// made once here (in f64), so the frames need no f64 arithmetic.
    #[cfg(feature = "f32-fft")]
    pub fn new_f32(cfg: MelConfig) -> Result<LogMel, Error> {
        let mut s = LogMel::new(cfg)?;
        let n = cfg.n_fft;
        let mut t = F32Tables {
            window: [0.0; MAX_FFT],
            band: [NO_BAND; MAX_FFT / 2 + 1],
            weights: [[0.0; 2]; MAX_FFT / 2 + 1],
            frame: [0.0; MAX_FFT],
            power: [0.0; MAX_FFT / 2 + 1],
            energy: [0.0; MAX_MELS],
        };
        for (w, &v) in t.window[..n].iter_mut().zip(&s.window[..n]) {
            *w = v as f32;
        }
        let bin_hz = cfg.sample_rate as f64 / n as f64;
        for k in 0..=n / 2 {
            let f = k as f64 * bin_hz;
            for m in 0..cfg.n_mels {
                let (f0, f1, f2) = (s.edges[m], s.edges[m + 1], s.edges[m + 2]);
                let w = ((f - f0) / (f1 - f0)).min((f2 - f) / (f2 - f1));
                if w > 0.0 {
                    let w = (w * 2.0 / (f2 - f0)) as f32;
                    if t.band[k] == NO_BAND {
                        t.band[k] = m as u8;
                        t.weights[k][0] = w;
                    } else {
                        t.weights[k][1] = w;
                    }
                }
            }
        }
        s.f32 = Some(t);
        Ok(s)
    }

    pub fn config(&self) -> &MelConfig {
        &self.cfg
    }

    /// Start a new clip (the window and filters are kept).
    pub fn reset(&mut self) {
        self.received = 0;
        self.next_frame = 0;
        self.ring = [0.0; MAX_FFT];
    }

    /// Feed samples (at `sample_rate`); `emit` gets each completed frame's `[n_mels]` log powers.
    /// A NaN or infinite sample is an error and nothing of this chunk is taken.
    pub fn push(&mut self, samples: &[f32], emit: &mut dyn FnMut(&[f32])) -> Result<(), Error> {
        if let Some(index) = samples.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { what: "audio samples", index });
        }
        let (n, pad, hop) = (self.cfg.n_fft, self.cfg.n_fft / 2, self.cfg.hop);
        for &x in samples {
            self.ring[self.received % n] = x;
            self.received += 1;
            // frame t covers samples [t·hop − pad, t·hop + pad): complete once t·hop + pad are in
            while self.next_frame * hop + pad <= self.received {
                self.frame(self.next_frame, emit);
                self.next_frame += 1;
            }
        }
        Ok(())
    }

    /// End of the clip: emit the remaining frames, zero-padded, up to 1 + ⌊samples / hop⌋.
    pub fn finish(&mut self, emit: &mut dyn FnMut(&[f32])) {
        let total = self.cfg.frames(self.received);
        while self.next_frame < total {
            self.frame(self.next_frame, emit);
            self.next_frame += 1;
        }
    }

    #[cfg(feature = "f32-fft")]
    fn frame_f32(&mut self, t: usize, emit: &mut dyn FnMut(&[f32])) -> bool {
        let cfg = self.cfg;
        let (n, pad) = (cfg.n_fft, cfg.n_fft / 2);
        let Some(tb) = self.f32.as_mut() else { return false };
        for k in 0..n {
            let i = (t * cfg.hop + k) as isize - pad as isize;
            let x = if i >= 0 && (i as usize) < self.received { self.ring[i as usize % n] } else { 0.0 };
            tb.frame[k] = x * tb.window[k];
        }
        super::fft32::power_spectrum(&mut tb.frame[..n], &mut tb.power);
        tb.energy[..cfg.n_mels].fill(0.0);
        for k in 0..=n / 2 {
            let m = tb.band[k] as usize;
            if tb.band[k] != NO_BAND {
                tb.energy[m] += tb.weights[k][0] * tb.power[k];
                if m + 1 < cfg.n_mels {
                    tb.energy[m + 1] += tb.weights[k][1] * tb.power[k];
                }
            }
        }
        let floor = cfg.floor() as f32;
        for (o, &e) in self.out.iter_mut().zip(&tb.energy[..cfg.n_mels]) {
            *o = libm::logf(e.max(floor));
        }
        emit(&self.out[..cfg.n_mels]);
        true
    }

    fn frame(&mut self, t: usize, emit: &mut dyn FnMut(&[f32])) {
        #[cfg(feature = "f32-fft")]
        if self.frame_f32(t, emit) {
            return;
        }
        let cfg = self.cfg;
        let (n, pad) = (cfg.n_fft, cfg.n_fft / 2);
        for k in 0..n {
            // sample index t·hop − pad + k, zero outside the clip so far
            let i = (t * cfg.hop + k) as isize - pad as isize;
            let x = if i >= 0 && (i as usize) < self.received { self.ring[i as usize % n] as f64 } else { 0.0 };
            self.re[k] = x * self.window[k];
            self.im[k] = 0.0;
        }
        fft(&mut self.re[..n], &mut self.im[..n], &self.twiddles);
        let bin_hz = cfg.sample_rate as f64 / n as f64;
        let bins = n / 2 + 1;
        for m in 0..cfg.n_mels {
            let (f0, f1, f2) = (self.edges[m], self.edges[m + 1], self.edges[m + 2]);
            let norm = 2.0 / (f2 - f0);
            let first = libm::ceil(f0 / bin_hz).max(0.0) as usize;
            let last = (libm::floor(f2 / bin_hz) as usize).min(bins - 1);
            let mut energy = 0.0f64;
            for k in first..=last {
                let f = k as f64 * bin_hz;
                let w = ((f - f0) / (f1 - f0)).min((f2 - f) / (f2 - f1));
                if w > 0.0 {
                    // librosa stores the filter bank in float32
                    let w = (w * norm) as f32 as f64;
                    energy += w * (self.re[k] * self.re[k] + self.im[k] * self.im[k]);
                }
            }
            self.out[m] = libm::log(energy.max(cfg.floor())) as f32;
        }
        emit(&self.out[..cfg.n_mels]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // librosa.hz_to_mel(440.0) = 6.6, librosa.hz_to_mel(4000.0) = 35.16...; mel_to_hz inverts
    #[test]
    fn slaney_scale() {
        assert!((hz_to_mel(440.0) - 6.6).abs() < 1e-12);
        assert!((mel_to_hz(hz_to_mel(4000.0)) - 4000.0).abs() < 1e-9);
        assert!((hz_to_mel(1000.0) - 15.0).abs() < 1e-12);
    }

    #[test]
    fn chunking_does_not_change_the_frames() {
        let cfg = MelConfig { n_fft: 256, hop: 64, n_mels: 20, ..MelConfig::MOFUSION };
        let x: [f32; 1000] = core::array::from_fn(|i| libm::sinf(i as f32 * 0.05) * 0.5);
        let mut whole = [[0.0f32; 20]; 20];
        let mut count = 0;
        let mut m = LogMel::new(cfg).unwrap();
        let mut keep = |f: &[f32]| {
            whole[count].copy_from_slice(f);
            count += 1;
        };
        m.push(&x, &mut keep).unwrap();
        m.finish(&mut keep);
        assert_eq!(count, cfg.frames(1000));
        for chunk in [1, 7, 64, 333] {
            let mut m = LogMel::new(cfg).unwrap();
            let mut i = 0;
            let mut check = |f: &[f32]| {
                assert_eq!(f, &whole[i][..], "chunk {chunk} frame {i}");
                i += 1;
            };
            for c in x.chunks(chunk) {
                m.push(c, &mut check).unwrap();
            }
            m.finish(&mut check);
            assert_eq!(i, count);
        }
    }

    #[test]
    fn silence_is_the_floor_and_nan_is_refused() {
        let mut m = LogMel::new(MelConfig::MOFUSION).unwrap();
        let mut frames = 0;
        let mut check = |f: &[f32]| {
            assert!(f.iter().all(|&v| v == libm::log(1e-10) as f32));
            frames += 1;
        };
        m.push(&[0.0; 4000], &mut check).unwrap();
        m.finish(&mut check);
        assert_eq!(frames, 8);
        let mut ignore = |_: &[f32]| {};
        assert_eq!(m.push(&[0.0, f32::NAN], &mut ignore), Err(Error::NonFinite { what: "audio samples", index: 1 }));
    }
}
