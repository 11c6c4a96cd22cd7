//! The resampler's tables for the music front end's common case, made at build time: 11.025,
//! 22.05 and 44.1 kHz (CD-family audio) down to the front end's 16 kHz have 160–640 phases of
//! 200–555 taps, and evaluating their ~300,000 Kaiser-windowed sinc values at run time cost a
//! short clip most of its CPU. The same core function fills them as at run time, so the
//! bits are the same (IEEE f64 and the pure-Rust libm on every host).

use mofusion_core::audio::resample::{polyphase_table, PolyphaseShape};
use std::io::Write;

/// Rate pairs tabulated here (also listed in `src/io/resample.rs`).
const PAIRS: [(u32, u32); 3] = [(11_025, 16_000), (22_050, 16_000), (44_100, 16_000)];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../core/src/audio/resample.rs");
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    for (from, to) in PAIRS {
        let shape = PolyphaseShape::new(from, to).expect("positive rates");
        let mut table = vec![0.0f32; shape.entries().expect("a small table")];
        polyphase_table(from, to, &shape, &mut table).expect("the table's length");
        let mut f = std::fs::File::create(out.join(format!("resample-{from}-{to}.f32"))).expect("OUT_DIR is writable");
        for v in &table {
            f.write_all(&v.to_le_bytes()).expect("OUT_DIR is writable");
        }
    }
}
