//! The timesteps a DDIM run of S steps visits, by the spacings diffusers names. Computed one
//! at a time (no table), in f64 exactly as numpy would, rounding half to even.

use crate::error::Error;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spacing {
    /// `round(linspace(0, T−1, S))`, from the top.
    Linspace,
    /// `arange(S) · (T div S)`, from the top (starts below T−1 unless S divides T).
    Leading,
    /// `round(arange(T, 0, −T/S)) − 1`: starts at T−1.
    Trailing,
}

impl Spacing {
    pub const ALL: [Spacing; 3] = [Spacing::Linspace, Spacing::Leading, Spacing::Trailing];

    pub fn as_str(self) -> &'static str {
        match self {
            Spacing::Linspace => "linspace",
            Spacing::Leading => "leading",
            Spacing::Trailing => "trailing",
        }
    }

    /// The spacing diffusers calls `name`, or `None`.
    pub fn parse(name: &str) -> Option<Spacing> {
        Spacing::ALL.into_iter().find(|s| s.as_str() == name)
    }
}

/// Refuse a step count outside 1..=T.
pub fn check_steps(steps: u32, total: u32) -> Result<(), Error> {
    if steps == 0 || steps > total {
        return Err(Error::Request { field: "steps", reason: "must be in 1..=T (the model's diffusion steps)" });
    }
    Ok(())
}

/// The `i`-th timestep (i = 0 is the noisiest) of an S-step run over T steps.
pub fn timestep(spacing: Spacing, i: u32, steps: u32, total: u32) -> u32 {
    let (s, t) = (steps as f64, total as f64);
    let k = (steps - 1 - i) as f64; // index in the ascending list
    let v = match spacing {
        Spacing::Linspace => {
            if steps == 1 {
                0.0
            } else {
                libm::rint(k * ((t - 1.0) / (s - 1.0)))
            }
        }
        Spacing::Leading => k * (total / steps) as f64,
        Spacing::Trailing => libm::rint(t + i as f64 * (-t / s)) - 1.0,
    };
    v as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(spacing: Spacing, s: u32, t: u32) -> [u32; 10] {
        let mut out = [0; 10];
        for i in 0..s {
            out[i as usize] = timestep(spacing, i, s, t);
        }
        out
    }

    // np.linspace(0, 999, 10).round()[::-1]      -> [999 888 777 666 555 444 333 222 111 0]
    // (np.arange(0, 10) * (1000 // 10))[::-1]     -> [900 800 700 600 500 400 300 200 100 0]
    // np.round(np.arange(1000, 0, -1000 / 10)) - 1 -> [999 899 799 699 599 499 399 299 199 99]
    // np.linspace(0, 999, 7).round()[::-1]       -> [999 832 666 500 333 166 0]  (499.5 → 500)
    #[test]
    fn match_numpy() {
        assert_eq!(all(Spacing::Linspace, 10, 1000), [999, 888, 777, 666, 555, 444, 333, 222, 111, 0]);
        assert_eq!(all(Spacing::Leading, 10, 1000), [900, 800, 700, 600, 500, 400, 300, 200, 100, 0]);
        assert_eq!(all(Spacing::Trailing, 10, 1000), [999, 899, 799, 699, 599, 499, 399, 299, 199, 99]);
        assert_eq!(&all(Spacing::Linspace, 7, 1000)[..7], &[999, 832, 666, 500, 333, 166, 0]);
    }

    #[test]
    fn full_length_visits_every_step_once() {
        for sp in [Spacing::Linspace, Spacing::Leading, Spacing::Trailing] {
            for i in 0..1000 {
                assert_eq!(timestep(sp, i, 1000, 1000), 999 - i, "{sp:?}");
            }
        }
        assert_eq!(timestep(Spacing::Trailing, 0, 1, 1000), 999);
        assert!(check_steps(0, 1000).is_err());
        assert!(check_steps(1001, 1000).is_err() && check_steps(1000, 1000).is_ok());
    }
}
