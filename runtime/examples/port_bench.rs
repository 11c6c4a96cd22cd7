//! How many of each product instruction this core issues a cycle: 12 independent
//! `vpmaddwd` (the int8 kernels' 16-bit multiply-add, 16 multiply-adds each), `vpmaddubsw`
//! (8-bit activations' multiply-add, 32 each), `vfmadd231ps` (the f32 kernels', 8 each) and
//! `vpaddd` a round, timed over 10⁸ rounds; the FMA round (two a cycle on every AVX2 core)
//! gives the clock, and so the others' rate a cycle; then 6 `vfmadd231ps` and 6 `vpmaddwd` in
//! one round (do they share pipes?), and 6 `vpmaddwd` each added into an accumulator by
//! `vpaddd` (the int8 kernels' pattern: do the adds cost a multiply slot?).
//!
//! `cargo run --release -p mofusion-runtime --example port_bench`

#[cfg(target_arch = "x86_64")]
const ROUNDS: u64 = 100_000_000;

// a round: the given instructions on ymm0–ymm13, ROUNDS times
#[cfg(target_arch = "x86_64")]
macro_rules! asm_round {
    ($($line:expr),+ $(,)?) => {
        // SAFETY: AVX2 + FMA checked above; the instructions touch only the named registers
        || unsafe {
            for _ in 0..ROUNDS {
                core::arch::asm!(
                    $($line),+,
                    out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _,
                    out("ymm4") _, out("ymm5") _, out("ymm6") _, out("ymm7") _,
                    out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
                    out("ymm12") _, out("ymm13") _,
                    options(nomem, nostack, preserves_flags)
                );
            }
        }
    };
}
// 12 of one instruction, each into its own register
#[cfg(target_arch = "x86_64")]
macro_rules! round {
    ($op:literal) => {
        asm_round!(
            concat!($op, " ymm0, ymm12, ymm13"),
            concat!($op, " ymm1, ymm12, ymm13"),
            concat!($op, " ymm2, ymm12, ymm13"),
            concat!($op, " ymm3, ymm12, ymm13"),
            concat!($op, " ymm4, ymm12, ymm13"),
            concat!($op, " ymm5, ymm12, ymm13"),
            concat!($op, " ymm6, ymm12, ymm13"),
            concat!($op, " ymm7, ymm12, ymm13"),
            concat!($op, " ymm8, ymm12, ymm13"),
            concat!($op, " ymm9, ymm12, ymm13"),
            concat!($op, " ymm10, ymm12, ymm13"),
            concat!($op, " ymm11, ymm12, ymm13"),
        )
    };
}

/// Nanoseconds a round of `f` (ROUNDS rounds) takes.
#[cfg(target_arch = "x86_64")]
fn time(f: &dyn Fn()) -> f64 {
    let t0 = std::time::Instant::now();
    f();
    t0.elapsed().as_secs_f64() / ROUNDS as f64 * 1e9
}

/// 6 FMAs and 6 integer multiply-adds in one round: do they share pipes?
#[cfg(target_arch = "x86_64")]
fn mixed() -> f64 {
    time(&asm_round!(
        "vfmadd231ps ymm0, ymm12, ymm13",
        "vpmaddwd ymm1, ymm12, ymm13",
        "vfmadd231ps ymm2, ymm12, ymm13",
        "vpmaddwd ymm3, ymm12, ymm13",
        "vfmadd231ps ymm4, ymm12, ymm13",
        "vpmaddwd ymm5, ymm12, ymm13",
        "vfmadd231ps ymm6, ymm12, ymm13",
        "vpmaddwd ymm7, ymm12, ymm13",
        "vfmadd231ps ymm8, ymm12, ymm13",
        "vpmaddwd ymm9, ymm12, ymm13",
        "vfmadd231ps ymm10, ymm12, ymm13",
        "vpmaddwd ymm11, ymm12, ymm13",
    ))
}

/// The int8 kernels' pattern: each product added into an accumulator (ymm6–ymm11).
#[cfg(target_arch = "x86_64")]
fn with_adds() -> f64 {
    time(&asm_round!(
        "vpmaddwd ymm0, ymm12, ymm13",
        "vpaddd ymm6, ymm6, ymm0",
        "vpmaddwd ymm1, ymm12, ymm13",
        "vpaddd ymm7, ymm7, ymm1",
        "vpmaddwd ymm2, ymm12, ymm13",
        "vpaddd ymm8, ymm8, ymm2",
        "vpmaddwd ymm3, ymm12, ymm13",
        "vpaddd ymm9, ymm9, ymm3",
        "vpmaddwd ymm4, ymm12, ymm13",
        "vpaddd ymm10, ymm10, ymm4",
        "vpmaddwd ymm5, ymm12, ymm13",
        "vpaddd ymm11, ymm11, ymm5",
    ))
}

#[cfg(target_arch = "x86_64")]
fn main() {
    if !(std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")) {
        println!("this CPU has no AVX2 + FMA");
        return;
    }
    // vfmadd231ps accumulates into its destination: 12 chains of 4-cycle latency, issued at
    // two a cycle, take 6 cycles a round
    let fma = time(&round!("vfmadd231ps"));
    let ghz = 6.0 / fma;
    println!("12 × vfmadd231ps: {fma:.2} ns a round → {ghz:.2} GHz at two a cycle");
    for (name, ns, macs) in [
        ("vpmaddwd", time(&round!("vpmaddwd")), 16),
        ("vpmaddubsw", time(&round!("vpmaddubsw")), 32),
        ("vpaddd", time(&round!("vpaddd")), 0),
    ] {
        let per_cycle = 12.0 / (ns * ghz);
        let rate =
            if macs > 0 { format!(" ({:.0} multiply-adds a cycle)", per_cycle * macs as f64) } else { String::new() };
        println!("12 × {name}: {ns:.2} ns a round → {per_cycle:.2} a cycle{rate}");
    }
    println!("vfmadd231ps: 2.00 a cycle (16 multiply-adds a cycle)");
    // whether the integer multiply-add has a pipe of its own or takes one of the FMAs'
    let ns = mixed();
    let cycles = ns * ghz;
    println!(
        "6 × vfmadd231ps + 6 × vpmaddwd: {ns:.2} ns a round → {cycles:.2} cycles ({:.0} multiply-adds a cycle)",
        (6.0 * 8.0 + 6.0 * 16.0) / cycles
    );
    let ns = with_adds();
    println!("6 × vpmaddwd, each added by vpaddd: {ns:.2} ns a round → {:.2} cycles", ns * ghz);
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("x86-64 only");
}
