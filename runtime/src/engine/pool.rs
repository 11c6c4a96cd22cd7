//! A fixed set of worker threads that run "for each i in 0..tasks" jobs and allocate nothing
//! per job (rayon's injector allocates a block every 63 jobs sent from outside its pool, which
//! breaks the no-allocation promise of the hot path).
//!
//! The caller takes part in its own job. A job started from inside a job (a product inside a
//! parallel attention head), or while another thread's job holds the pool, runs on the calling
//! thread alone: the partition never changes a result, only who computes it.
//!
//! A job's hand-offs go through one atomic word, without a lock: the submitter publishes it,
//! a worker joins and finishes it, the submitter closes it: each is one cache-line trip
//! between the cores, where a lock taken and released on each side costs several
//! (`--example pool_bench` measures a job's own cost). Locks and condvars remain for
//! sleeping only.

use std::cell::{Cell, UnsafeCell};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, TryLockError};
use std::thread::JoinHandle;

/// The most threads a pool starts (a `RAYON_NUM_THREADS=100000` or a typo must not spawn
/// that many).
pub const MAX_THREADS: usize = 256;

thread_local! {
    /// True on a pool's workers and on a caller while its job runs.
    static IN_JOB: Cell<bool> = const { Cell::new(false) };
}

/// The job word's fields: the job's number in the high 32 bits, then whether workers may
/// still join it (bit 31), how many did (bits 16–30) and how many of those have finished
/// (bits 0–14): counts up to 32 767, far above [`MAX_THREADS`].
const GEN_SHIFT: u32 = 32;
const OPEN: u64 = 1 << 31;
const ENTERED: u64 = 1 << 16;
const FINISHED: u64 = 1;
const COUNT: u64 = 0x7fff;

fn generation(w: u64) -> u64 {
    w >> GEN_SHIFT
}
fn entered(w: u64) -> u64 {
    (w / ENTERED) & COUNT
}
fn finished(w: u64) -> u64 {
    w & COUNT
}

/// What the threads of a job share, on one cache line: a job's hand-offs are the line's
/// trips between the cores (the submitter publishes, a worker joins and finishes, the
/// submitter closes), each a few tens of ns on one core complex and ~200 ns across two.
#[repr(align(128))]
struct Line {
    /// The job word (see [`GEN_SHIFT`]): published by the submitter, joined and finished by
    /// workers with compare-and-swap and add, closed by the submitter once every worker that
    /// joined has finished. A worker reads the job only after its join succeeded, and a job is
    /// replaced only after it was closed, so no worker ever reads a job that is not live.
    word: AtomicU64,
    /// The live job's tasks not yet claimed, `front..back`: the front in the low 32 bits,
    /// `back + BACK_BIAS` in the high 32 (see [`claim`]).
    ends: AtomicU64,
    /// The live job's closure (written by the submitter between a close and the next publish,
    /// while no worker can join).
    f: UnsafeCell<*const (dyn Fn(usize) + Sync)>,
}

struct Shared {
    line: Line,
    /// Sleepers' lock and their condvars: workers sleep on `wake` after [`SPIN`] rounds with
    /// no job, a submitter on `done` after as many waiting for its workers. Each sleeper
    /// counts itself in `sleeping` / `submitter_sleeps` and looks at the word once more
    /// under the lock; the other side changes the word, then looks at the count, and takes
    /// the lock to signal only when someone sleeps (a notify is a system call even with no
    /// waiter, two per job).
    sleep: Mutex<()>,
    wake: Condvar,
    done: Condvar,
    sleeping: AtomicUsize,
    submitter_sleeps: AtomicUsize,
    stop: AtomicBool,
}

// SAFETY: the job's fields are written only by the thread holding `Pool::submit` while the
// word is closed, and read only by a worker whose join of the word that published them
// succeeded (see `Line::word`); the closure is `Sync` and outlives the job
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// Spin rounds (`spin_loop` hints) before a thread sleeps: some tens of µs (a product is
/// ~100 µs; a futex wake-up costs tens of µs, which made 2 threads slower than 1 on the
/// shipped model).
const SPIN: usize = 4000;

pub struct Pool {
    shared: Arc<Shared>,
    /// Serialises submitters; a second submitter runs its job alone.
    submit: Mutex<u64>,
    workers: Vec<JoinHandle<()>>,
    threads: usize,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pool({} threads)", self.threads)
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Pool {
    /// A pool of `threads` threads in all (the caller counts as one; at least 1, at most
    /// [`MAX_THREADS`]).
    pub fn new(threads: usize) -> Pool {
        let threads = threads.clamp(1, MAX_THREADS);
        let nothing: &(dyn Fn(usize) + Sync) = &|_| {};
        let shared = Arc::new(Shared {
            line: Line { word: AtomicU64::new(0), ends: AtomicU64::new(0), f: UnsafeCell::new(nothing as *const _) },
            sleep: Mutex::new(()),
            wake: Condvar::new(),
            done: Condvar::new(),
            sleeping: AtomicUsize::new(0),
            submitter_sleeps: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        });
        // every worker is running when `new` returns, so a thread's start-up (std allocates
        // for it on the new thread) never lands inside a caller's first generation
        let started = Arc::new(std::sync::Barrier::new(threads));
        let workers = (1..threads)
            .map(|i| {
                let s = Arc::clone(&shared);
                let started = Arc::clone(&started);
                std::thread::Builder::new()
                    .name(format!("mofusion-{i}"))
                    .spawn(move || {
                        started.wait();
                        drop(started);
                        worker(&s, i)
                    })
                    .expect("spawning a worker thread")
            })
            .collect();
        started.wait();
        Pool { shared, submit: Mutex::new(0), workers, threads }
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// `f(i)` for every `i` in `0..tasks`, on every thread of the pool; returns when all ran.
    pub fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        if tasks <= 1 || self.threads == 1 || IN_JOB.with(Cell::get) {
            return (0..tasks).for_each(f);
        }
        if tasks > MAX_TASKS {
            // the task numbers must fit `Line::ends`' halves
            return (0..tasks).step_by(MAX_TASKS).for_each(|start| {
                self.run(MAX_TASKS.min(tasks - start), &|i| f(start + i));
            });
        }
        let mut generation = match self.submit.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => return (0..tasks).for_each(f),
        };
        let s = &*self.shared;
        let line = &s.line;
        *generation += 1;
        let gen = *generation & 0xffff_ffff;
        // SAFETY: the word is closed (the last job's close, or never opened): no worker can
        // join, so none reads these; the pointer's lifetime ends with this call, after the
        // close below
        unsafe {
            let f: *const (dyn Fn(usize) + Sync) = f;
            *line.f.get() =
                std::mem::transmute::<*const (dyn Fn(usize) + Sync), *const (dyn Fn(usize) + Sync + 'static)>(f);
        }
        line.ends.store(((tasks as u64) + BACK_BIAS) << 32, Ordering::Relaxed);
        line.word.store(gen << GEN_SHIFT | OPEN, Ordering::SeqCst);
        // a worker about to sleep counted itself, then looked at the word under the lock:
        // either it saw the job or it is counted here
        if s.sleeping.load(Ordering::SeqCst) > 0 {
            let _g = lock(&s.sleep);
            s.wake.notify_all();
        }
        IN_JOB.with(|j| j.set(true));
        claim(line, f, false);
        IN_JOB.with(|j| j.set(false));
        // close the job once every worker that joined has finished (their C writes are seen
        // through the word: released by their finish, acquired here)
        let mut spins = 0;
        loop {
            let w = line.word.load(Ordering::Acquire);
            if entered(w) == finished(w) {
                if line.word.compare_exchange(w, gen << GEN_SHIFT, Ordering::AcqRel, Ordering::Acquire).is_ok() {
                    break;
                }
                continue;
            }
            if spins < SPIN {
                spins += 1;
                std::hint::spin_loop();
                continue;
            }
            let g = lock(&s.sleep);
            s.submitter_sleeps.store(1, Ordering::SeqCst);
            let w = line.word.load(Ordering::SeqCst);
            let g = if entered(w) != finished(w) { s.done.wait(g).unwrap_or_else(|e| e.into_inner()) } else { g };
            s.submitter_sleeps.store(0, Ordering::SeqCst);
            drop(g);
        }
    }
}

/// Added to `Line::ends`' back: the one thread that claims from the back stops at its first
/// failed claim, which leaves the back at most one below the front.
const BACK_BIAS: u64 = 1 << 16;
/// The most tasks one job of the pool takes (`run` cuts a larger one into jobs this long).
const MAX_TASKS: usize = 1 << 31;

/// Runs tasks until none is left, claimed from the front (the caller, and the workers after
/// the first) or from the back (the first worker), each claim one atomic add to `ends` (a
/// claim that finds the front at the back has claimed nothing). So with two threads the
/// caller runs a prefix of every job's tasks and the worker the rest: a product cut into row
/// bands in order ([`crate::engine::gemm`]) keeps each band on the thread that wrote its rows the
/// product before.
fn claim(line: &Line, f: &(dyn Fn(usize) + Sync), from_back: bool) {
    loop {
        let w = if from_back {
            line.ends.fetch_sub(1 << 32, Ordering::Relaxed)
        } else {
            line.ends.fetch_add(1, Ordering::Relaxed)
        };
        let (front, back) = ((w & 0xffff_ffff) + BACK_BIAS, w >> 32);
        if front >= back {
            return;
        }
        f((if from_back { back - 1 } else { front } - BACK_BIAS) as usize);
    }
}

/// The job word once it differs from a word of generation `seen`: spinning, then asleep;
/// None when the pool stops.
fn next_word(s: &Shared, seen: u64) -> Option<u64> {
    let line = &s.line;
    loop {
        for _ in 0..SPIN {
            let w = line.word.load(Ordering::Acquire);
            if generation(w) != seen {
                return Some(w);
            }
            std::hint::spin_loop();
        }
        let g = lock(&s.sleep);
        s.sleeping.fetch_add(1, Ordering::SeqCst);
        let w = line.word.load(Ordering::SeqCst);
        let g = if generation(w) == seen && !s.stop.load(Ordering::SeqCst) {
            s.wake.wait(g).unwrap_or_else(|e| e.into_inner())
        } else {
            g
        };
        s.sleeping.fetch_sub(1, Ordering::SeqCst);
        drop(g);
        if s.stop.load(Ordering::SeqCst) {
            return None;
        }
    }
}

fn worker(s: &Shared, index: usize) {
    IN_JOB.with(|j| j.set(true));
    let line = &s.line;
    let mut seen = 0u64;
    while let Some(mut w) = next_word(s, seen) {
        // join while the job is open (a failed swap: another worker joined or finished, or
        // the job closed; look again)
        loop {
            if w & OPEN == 0 {
                seen = generation(w);
                break;
            }
            match line.word.compare_exchange_weak(w, w + ENTERED, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => {
                    seen = generation(w);
                    // SAFETY: joined: the job is live until this worker finishes (see `Line`)
                    let f = unsafe { &**line.f.get() };
                    claim(line, f, index == 1);
                    line.word.fetch_add(FINISHED, Ordering::SeqCst);
                    if s.submitter_sleeps.load(Ordering::SeqCst) != 0 {
                        let _g = lock(&s.sleep);
                        s.done.notify_all();
                    }
                    break;
                }
                Err(now) => {
                    if generation(now) != generation(w) {
                        break;
                    }
                    w = now;
                }
            }
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        {
            let _g = lock(&self.shared.sleep);
            self.shared.wake.notify_all();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_runs_once_and_nested_jobs_run_inline() {
        let pool = Pool::new(4);
        let hits: Vec<AtomicUsize> = (0..1000).map(|_| AtomicUsize::new(0)).collect();
        for _ in 0..50 {
            pool.run(1000, &|i| {
                hits[i].fetch_add(1, Ordering::Relaxed);
                if i == 3 {
                    // a job inside a job: inline, on this thread
                    pool.run(10, &|_| {});
                }
            });
        }
        assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 50));
        assert_eq!(Pool::new(0).threads(), 1);
    }

    #[test]
    fn back_to_back_short_jobs_each_run_their_own_tasks_once() {
        // workers join, finish and miss jobs of a few tasks while the next is published: a
        // worker running a closed job's closure (or the next job's with the old count) would
        // add to the wrong job's counts or past its tasks (8 threads on fewer cores: workers
        // descheduled after joining, which the caller must wait for)
        for threads in [2, 3, 8] {
            let pool = Pool::new(threads);
            for job in 0..20_000usize {
                let tasks = 2 + job % 4;
                let hits: [AtomicUsize; 6] = Default::default();
                pool.run(tasks, &|i| {
                    hits[i].fetch_add(job + 1, Ordering::Relaxed);
                });
                for (i, h) in hits.iter().enumerate() {
                    let want = if i < tasks { job + 1 } else { 0 };
                    assert_eq!(h.load(Ordering::Relaxed), want, "job {job}, task {i}, {threads} threads");
                }
            }
        }
    }

    #[test]
    fn with_two_threads_the_caller_runs_a_prefix_of_each_job_and_the_worker_the_rest() {
        // the caller claims from the front and the worker from the back; task 0 waits for
        // another task to finish, so the worker takes part in every job (a claim from the wrong
        // end, or one counter for both, interleaves the two threads' tasks)
        let pool = Pool::new(2);
        let caller = std::thread::current().id();
        for job in 0..500usize {
            let tasks = 2 + job % 40;
            let mine: Vec<AtomicBool> = (0..tasks).map(|_| AtomicBool::new(false)).collect();
            let others = AtomicUsize::new(0);
            pool.run(tasks, &|i| {
                mine[i].store(std::thread::current().id() == caller, Ordering::Relaxed);
                if i == 0 {
                    let t0 = std::time::Instant::now();
                    while others.load(Ordering::Acquire) == 0 {
                        assert!(t0.elapsed().as_secs() < 20, "job {job}: no other task ran");
                        std::thread::yield_now();
                    }
                } else {
                    others.fetch_add(1, Ordering::Release);
                }
            });
            let split = mine.iter().take_while(|m| m.load(Ordering::Relaxed)).count();
            assert!(mine[split..].iter().all(|m| !m.load(Ordering::Relaxed)), "job {job}: interleaved");
            assert!(split < tasks && !mine[tasks - 1].load(Ordering::Relaxed), "job {job}: the worker ran none");
        }
    }

    #[test]
    fn sleeping_workers_wake_for_the_next_job_and_share_it() {
        // workers sleep after their spin; the condvars are signalled only for sleepers, so a
        // lost wake-up would leave the job to the caller alone (or hang the wait for them)
        let pool = Pool::new(3);
        for round in 0..20 {
            if round % 4 == 0 {
                std::thread::sleep(std::time::Duration::from_millis(30));
            }
            let threads: Mutex<Vec<std::thread::ThreadId>> = Mutex::new(Vec::new());
            pool.run(64, &|_| {
                std::thread::sleep(std::time::Duration::from_micros(300));
                threads.lock().unwrap().push(std::thread::current().id());
            });
            let mut ids = threads.into_inner().unwrap();
            assert_eq!(ids.len(), 64);
            ids.sort_by_key(|id| format!("{id:?}"));
            ids.dedup();
            assert!(ids.len() >= 2, "round {round}: the job ran on {} thread(s)", ids.len());
        }
    }
}
