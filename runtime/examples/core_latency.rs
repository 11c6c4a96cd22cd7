//! How long one cache line takes to go from one thread's core to another's and back: two
//! threads hand a counter to each other through an atomic in its own line, 200 000 round
//! trips a run, the median of 9 runs. Threads on one core complex (a shared L3) take ~100 ns;
//! on two complexes, or two sockets, several times that, and every product whose output the
//! other thread reads next pays it per line (the 2-thread step follows it: docs/PERFORMANCE.md).
//!
//! `cargo run --release -p mofusion-runtime --example core_latency`
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The counter alone in its cache lines (128 bytes: the adjacent-line prefetcher pairs lines).
#[repr(align(128))]
struct Line(AtomicU64);

/// Mean round trip in ns over `n` hand-offs: this thread writes odd values, the other even.
fn round_trip(n: u64) -> f64 {
    let line = Arc::new(Line(AtomicU64::new(0)));
    let other = Arc::clone(&line);
    let echo = std::thread::spawn(move || {
        for i in 0..n {
            while other.0.load(Ordering::Acquire) != 2 * i + 1 {
                std::hint::spin_loop();
            }
            other.0.store(2 * i + 2, Ordering::Release);
        }
    });
    // the echo thread running before the clock starts
    std::thread::sleep(std::time::Duration::from_millis(1));
    let t0 = Instant::now();
    for i in 0..n {
        line.0.store(2 * i + 1, Ordering::Release);
        while line.0.load(Ordering::Acquire) != 2 * i + 2 {
            std::hint::spin_loop();
        }
    }
    let ns = t0.elapsed().as_secs_f64() * 1e9 / n as f64;
    echo.join().expect("the echo thread");
    ns
}

fn main() {
    let mut runs: Vec<f64> = (0..9).map(|_| round_trip(200_000)).collect();
    runs.sort_by(f64::total_cmp);
    println!("core-to-core round trip: median {:.0} ns (9 runs, {:.0}–{:.0} ns)", runs[4], runs[0], runs[8]);
}
