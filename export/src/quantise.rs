//! How weight matrices are stored: f32, f16, or symmetric int8 with one f32 scale per output
//! channel, the scale either max-abs (no clipping) or the clip that minimises the channel's
//! squared rounding-plus-clipping error; chosen tensors (name prefixes) kept in f16.

/// How weight matrices and kernels are stored; biases, norms and statistics stay f32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightType {
    F32,
    F16,
    /// Symmetric int8, one f32 scale per output channel.
    Int8,
}

impl WeightType {
    pub fn parse(s: &str) -> Option<WeightType> {
        match s {
            "f32" => Some(WeightType::F32),
            "f16" => Some(WeightType::F16),
            "int8" => Some(WeightType::Int8),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            WeightType::F32 => "f32",
            WeightType::F16 => "f16",
            WeightType::Int8 => "int8",
        }
    }
}

/// How an int8 channel's scale is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScaleRule {
    /// scale = max|w| / 127: nothing clipped.
    MaxAbs,
    /// scale = c / 127 with c ∈ {0.50, 0.51, …, 1.00}·max|w| minimising Σ (w − s·q(w))²,
    /// q(w) = clamp(round(w / s), −127, 127).
    Mse,
}

impl ScaleRule {
    pub fn parse(s: &str) -> Option<ScaleRule> {
        match s {
            "max" => Some(ScaleRule::MaxAbs),
            "mse" => Some(ScaleRule::Mse),
            _ => None,
        }
    }
}

/// The stored form of matrices.
#[derive(Clone, Debug, PartialEq)]
pub struct Quantisation {
    pub weight_type: WeightType,
    pub scale: ScaleRule,
    /// With int8: tensors whose names start with one of these are stored in f16.
    pub keep_f16: Vec<String>,
}

impl Quantisation {
    pub fn plain(weight_type: WeightType) -> Quantisation {
        Quantisation { weight_type, scale: ScaleRule::MaxAbs, keep_f16: vec![] }
    }

    /// The weight type tensor `name` is stored in.
    pub fn type_of(&self, name: &str) -> WeightType {
        if self.weight_type == WeightType::Int8 && self.keep_f16.iter().any(|p| name.starts_with(p.as_str())) {
            WeightType::F16
        } else {
            self.weight_type
        }
    }
}

fn error(values: &[f32], scale: f32) -> f64 {
    values
        .iter()
        .map(|&v| {
            let q = (v / scale).round().clamp(-127.0, 127.0);
            (v as f64 - (q * scale) as f64).powi(2)
        })
        .sum()
}

/// Symmetric int8 per output channel (axis `out_axis` of `shape`): (q, scale per channel).
pub fn quantise_int8(values: &[f32], shape: &[usize], out_axis: usize, rule: ScaleRule) -> (Vec<i8>, Vec<f32>) {
    let outputs = shape[out_axis];
    let inner: usize = shape[out_axis + 1..].iter().product();
    let channel = |i: usize| (i / inner) % outputs;
    let mut per: Vec<Vec<f32>> = vec![vec![]; outputs];
    for (i, &v) in values.iter().enumerate() {
        per[channel(i)].push(v);
    }
    let scale: Vec<f32> = per
        .iter()
        .map(|w| {
            let max = w.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            if max == 0.0 || rule == ScaleRule::MaxAbs {
                return max / 127.0;
            }
            let mut best = (error(w, max / 127.0), max / 127.0);
            for k in 50..100 {
                let s = max * k as f32 / 100.0 / 127.0;
                let e = error(w, s);
                if e < best.0 {
                    best = (e, s);
                }
            }
            best.1
        })
        .collect();
    let q = values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let s = scale[channel(i)];
            if s == 0.0 {
                0
            } else {
                (v / s).round().clamp(-127.0, 127.0) as i8
            }
        })
        .collect();
    (q, scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn int8_is_per_output_channel_and_symmetric() {
        // [out=2, in=3]: channel 0 max 1.27 → scale 0.01; channel 1 all zero → scale 0
        let (q, s) = quantise_int8(&[1.27, -0.5, 0.004, 0.0, 0.0, 0.0], &[2, 3], 0, ScaleRule::MaxAbs);
        assert_eq!(s, vec![0.01, 0.0]);
        assert_eq!(q, vec![127, -50, 0, 0, 0, 0]);
        // [in=2, out=2, k=1] with outputs on axis 1
        let (q, s) = quantise_int8(&[1.0, 2.0, -1.0, 0.5], &[2, 2, 1], 1, ScaleRule::MaxAbs);
        assert_eq!(s, vec![1.0 / 127.0, 2.0 / 127.0]);
        assert_eq!(q, vec![127, 127, -127, 32]);
    }

    #[test]
    fn mse_scales_clip_an_outlier_and_lower_the_error() {
        // 100,000 weights within ±0.01 and one at 0.04: max-abs spends the grid on the outlier;
        // clipping it costs (0.04 − c)² once and saves rounding error on every other weight
        let mut w: Vec<f32> = (0..100_000).map(|i| ((i as f32) * 0.37).sin() * 0.01).collect();
        w.push(0.04);
        let shape = [1, w.len()];
        let err = |rule| {
            let (q, s) = quantise_int8(&w, &shape, 0, rule);
            w.iter().zip(&q).map(|(&v, &q)| (v as f64 - (q as f32 * s[0]) as f64).powi(2)).sum::<f64>()
        };
        let (max, mse) = (err(ScaleRule::MaxAbs), err(ScaleRule::Mse));
        assert!(mse < 0.9 * max, "mse {mse:e} vs max-abs {max:e}");
        let (_, s) = quantise_int8(&w, &shape, 0, ScaleRule::Mse);
        assert!(s[0] < 0.04 / 127.0, "the outlier is clipped: scale {}", s[0]);
    }

    #[test]
    fn kept_tensors_are_f16() {
        let q =
            Quantisation { weight_type: WeightType::Int8, scale: ScaleRule::Mse, keep_f16: vec!["init_conv.".into()] };
        assert_eq!(q.type_of("init_conv.weight"), WeightType::F16);
        assert_eq!(q.type_of("downs.0.0.weight"), WeightType::Int8);
        assert_eq!(Quantisation::plain(WeightType::F16).type_of("init_conv.weight"), WeightType::F16);
    }
}
