//! The progress bar `generate` draws on stderr when stderr is a terminal: windows and steps,
//! redrawn in place at most every 50 ms, cleared at the end.

use mofusion::Progress;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

pub struct Bar {
    on: bool,
    start: Instant,
    last: Option<Instant>,
    sample: (usize, usize),
}

const WIDTH: usize = 30;

impl Bar {
    /// A bar that draws only when `wanted` and stderr is a terminal.
    pub fn new(wanted: bool) -> Bar {
        Bar { on: wanted && std::io::stderr().is_terminal(), start: Instant::now(), last: None, sample: (0, 1) }
    }

    /// Sample `i` of `k` begins.
    pub fn sample(&mut self, i: usize, k: usize) {
        self.sample = (i, k);
    }

    pub fn update(&mut self, p: Progress) {
        if !self.on || self.last.is_some_and(|t| t.elapsed() < Duration::from_millis(50)) {
            return;
        }
        self.last = Some(Instant::now());
        let (i, k) = self.sample;
        let done = (i as f64 + p.fraction()) / k as f64;
        let filled = (done * WIDTH as f64).round() as usize;
        let elapsed = self.start.elapsed().as_secs_f64();
        let eta = if done > 0.0 { elapsed / done - elapsed } else { 0.0 };
        let samples = if k > 1 { format!("sample {}/{k} ", i + 1) } else { String::new() };
        eprint!(
            "\r[{}{}] {samples}window {}/{} step {}/{} {elapsed:.1} s, {eta:.1} s left \x1b[K",
            "#".repeat(filled.min(WIDTH)),
            "-".repeat(WIDTH - filled.min(WIDTH)),
            p.window + 1,
            p.windows,
            p.step,
            p.steps
        );
        let _ = std::io::stderr().flush();
    }

    pub fn finish(&mut self) {
        if self.on && self.last.is_some() {
            eprint!("\r\x1b[K");
        }
    }
}
