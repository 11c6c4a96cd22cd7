//! A pool job's overhead: `pool.run(tasks, ..)` per job, with empty tasks and with tasks of
//! a fixed amount of arithmetic (about 1 and 4 µs each on one core), against that work alone.
//! `cargo run --release -p mofusion-runtime --example pool_bench [THREADS]`
use mofusion::engine::pool::Pool;
use std::hint::black_box;
use std::time::Instant;

/// `rounds` dependent multiply-adds (about 4 cycles each): a fixed amount of work.
fn work(rounds: usize) -> f64 {
    let mut x = black_box(1.0f64);
    for _ in 0..rounds {
        x = x * 0.999_999 + 1e-9;
    }
    x
}

fn main() {
    let threads: usize = std::env::args().nth(1).map_or(2, |s| s.parse().unwrap());
    let pool = Pool::new(threads);
    for rounds in [0usize, 800, 3200] {
        let reps = if rounds == 0 { 200_000 } else { 20_000 };
        let t0 = Instant::now();
        for _ in 0..reps {
            black_box(work(rounds));
        }
        let alone = t0.elapsed().as_secs_f64() / reps as f64;
        for tasks in [2usize, 4, 8] {
            let t0 = Instant::now();
            for _ in 0..reps {
                pool.run(tasks, &|_| {
                    black_box(work(rounds));
                });
            }
            let dt = t0.elapsed().as_secs_f64() / reps as f64;
            let ideal = alone * tasks.div_ceil(threads) as f64;
            println!(
                "{threads} threads, {tasks} tasks of {:.2} µs: {:.2} µs a job ({:.2} µs over the ideal)",
                alone * 1e6,
                dt * 1e6,
                (dt - ideal) * 1e6
            );
        }
    }
}
