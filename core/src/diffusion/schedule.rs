//! The diffusion schedule of `docs/MODEL.md`: β linear in β (`torch.linspace(β₁, β_T, T)`),
//! ᾱ_t = ∏_{s ≤ t}(1 − β_s), all in f64.

use crate::config::Config;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub steps: u32,
    pub beta_start: f64,
    pub beta_end: f64,
}

impl Schedule {
    pub fn from_config(cfg: &Config) -> Schedule {
        let d = &cfg.diffusion;
        Schedule { steps: d.steps, beta_start: d.beta_start, beta_end: d.beta_end }
    }

    /// β_t for t in 0..steps, as `torch.linspace` computes it (from the start for the first
    /// half, from the end for the second).
    pub fn beta(&self, t: u32) -> f64 {
        let n = self.steps as usize;
        if n == 1 {
            return self.beta_start;
        }
        let step = (self.beta_end - self.beta_start) / (n - 1) as f64;
        let i = t as usize;
        if i < n / 2 {
            self.beta_start + step * i as f64
        } else {
            self.beta_end - step * (n - 1 - i) as f64
        }
    }

    /// ᾱ_t for t in 0..steps; `None` (t = −1, before the first step) gives 1.
    pub fn alpha_bar(&self, t: Option<u32>) -> f64 {
        let Some(t) = t else { return 1.0 };
        let mut a = 1.0f64;
        for s in 0..=t {
            a *= 1.0 - self.beta(s);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // b = torch.linspace(1e-4, 0.02, 1000, dtype=torch.float64); a = torch.cumprod(1 - b, 0)
    // b[500] = 0.01005995995995996, a[0] = 0.9999, a[999] = 4.0358297653756754e-05
    #[test]
    fn matches_torch() {
        let s = Schedule { steps: 1000, beta_start: 1e-4, beta_end: 0.02 };
        assert!((s.beta(500) - 0.01005995995995996).abs() < 1e-17);
        assert_eq!(s.beta(0), 1e-4);
        assert_eq!(s.beta(999), 0.02);
        assert!((s.alpha_bar(Some(0)) - 0.9999).abs() < 1e-16);
        assert!((s.alpha_bar(Some(999)) / 4.0358297653756754e-05 - 1.0).abs() < 1e-12);
        assert_eq!(s.alpha_bar(None), 1.0);
    }
}
