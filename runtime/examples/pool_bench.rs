//! A pool job's overhead: `pool.run(tasks, ..)` with empty tasks, per job.
//! `cargo run --release -p mofusion-runtime --example pool_bench [THREADS]`
use mofusion::pool::Pool;
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let threads: usize = std::env::args().nth(1).map_or(2, |s| s.parse().unwrap());
    let pool = Pool::new(threads);
    for tasks in [1usize, 2, 4, 8] {
        let reps = 200_000;
        let t0 = Instant::now();
        for _ in 0..reps {
            pool.run(tasks, &|i| {
                black_box(i);
            });
        }
        let dt = t0.elapsed().as_secs_f64() / reps as f64;
        println!("{threads} threads, {tasks} empty tasks: {:.2} µs a job", dt * 1e6);
    }
}
