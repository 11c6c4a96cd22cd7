//! A fixed set of worker threads that run "for each i in 0..tasks" jobs and allocate nothing
//! per job (rayon's injector allocates a block every 63 jobs sent from outside its pool, which
//! breaks the no-allocation promise of the hot path).
//!
//! The caller takes part in its own job. A job started from inside a job (a product inside a
//! parallel attention head), or while another thread's job holds the pool, runs on the calling
//! thread alone: the partition never changes a result, only who computes it.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, TryLockError};
use std::thread::JoinHandle;

/// The most threads a pool starts (a `RAYON_NUM_THREADS=100000` or a typo must not spawn
/// that many).
pub const MAX_THREADS: usize = 256;

thread_local! {
    /// True on a pool's workers and on a caller while its job runs.
    static IN_JOB: Cell<bool> = const { Cell::new(false) };
}

/// A job: `f(i)` for every i below `tasks`, claimed one at a time from `next`.
struct Job {
    f: *const (dyn Fn(usize) + Sync),
    tasks: usize,
}

struct State {
    /// Bumped for every job; a worker runs each generation at most once.
    generation: u64,
    job: Option<Job>,
    /// Workers inside the current job.
    busy: usize,
    stop: bool,
}

// SAFETY: `Job::f` points to a `Sync` closure that the submitting thread keeps alive until
// every worker has left the job (`busy == 0`, checked under the lock before `job` is cleared).
unsafe impl Send for State {}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
    done: Condvar,
    next: AtomicUsize,
    /// `State::generation` and `State::busy`, readable without the lock: workers spin on the
    /// first and the submitter on the second for [`SPIN`] rounds before sleeping on a condvar
    /// (a product is ~100 µs; a futex wake-up costs tens of µs, which made 2 threads slower
    /// than 1 on the shipped model).
    published: AtomicU64,
    active: AtomicUsize,
    /// Workers asleep on `wake`, and whether a submitter sleeps on `done` (each changed under
    /// the state lock before sleeping): the condvars are signalled only when someone sleeps
    /// (a notify is a system call even with no waiter, two per job).
    sleeping: AtomicUsize,
    submitter_sleeps: AtomicUsize,
}

/// Spin rounds (`spin_loop` hints) before a thread sleeps: some tens of µs.
const SPIN: usize = 4000;

pub struct Pool {
    shared: Arc<Shared>,
    /// Serialises submitters; a second submitter runs its job alone.
    submit: Mutex<()>,
    workers: Vec<JoinHandle<()>>,
    threads: usize,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pool({} threads)", self.threads)
    }
}

fn lock(m: &Mutex<State>) -> MutexGuard<'_, State> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Pool {
    /// A pool of `threads` threads in all (the caller counts as one; at least 1, at most
    /// [`MAX_THREADS`]).
    pub fn new(threads: usize) -> Pool {
        let threads = threads.clamp(1, MAX_THREADS);
        let shared = Arc::new(Shared {
            state: Mutex::new(State { generation: 0, job: None, busy: 0, stop: false }),
            wake: Condvar::new(),
            done: Condvar::new(),
            next: AtomicUsize::new(0),
            published: AtomicU64::new(0),
            active: AtomicUsize::new(0),
            sleeping: AtomicUsize::new(0),
            submitter_sleeps: AtomicUsize::new(0),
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
                        worker(&s)
                    })
                    .expect("spawning a worker thread")
            })
            .collect();
        started.wait();
        Pool { shared, submit: Mutex::new(()), workers, threads }
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// `f(i)` for every `i` in `0..tasks`, on every thread of the pool; returns when all ran.
    pub fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        if tasks <= 1 || self.threads == 1 || IN_JOB.with(Cell::get) {
            return (0..tasks).for_each(f);
        }
        let _submitter = match self.submit.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => return (0..tasks).for_each(f),
        };
        let s = &*self.shared;
        s.next.store(0, Ordering::SeqCst);
        {
            let mut st = lock(&s.state);
            // SAFETY (lifetime): the pointer is cleared below, after every worker has left
            let f: *const (dyn Fn(usize) + Sync) = f;
            let f: *const (dyn Fn(usize) + Sync + 'static) = unsafe { std::mem::transmute(f) };
            st.job = Some(Job { f, tasks });
            st.generation += 1;
            s.published.store(st.generation, Ordering::Release);
        }
        // a worker about to sleep checked the generation under the lock: it either counted
        // itself asleep before the job was published (seen here) or saw the job
        if s.sleeping.load(Ordering::SeqCst) > 0 {
            s.wake.notify_all();
        }
        IN_JOB.with(|j| j.set(true));
        claim(s, f, tasks);
        IN_JOB.with(|j| j.set(false));
        for _ in 0..SPIN {
            if s.active.load(Ordering::Acquire) == 0 {
                break;
            }
            std::hint::spin_loop();
        }
        let mut st = lock(&s.state);
        while st.busy > 0 {
            s.submitter_sleeps.store(1, Ordering::SeqCst);
            st = s.done.wait(st).unwrap_or_else(|e| e.into_inner());
            s.submitter_sleeps.store(0, Ordering::SeqCst);
        }
        st.job = None;
    }
}

/// Run tasks until none is left.
fn claim(s: &Shared, f: &(dyn Fn(usize) + Sync), tasks: usize) {
    loop {
        let i = s.next.fetch_add(1, Ordering::SeqCst);
        if i >= tasks {
            return;
        }
        f(i);
    }
}

fn worker(s: &Shared) {
    IN_JOB.with(|j| j.set(true));
    let mut seen = 0u64;
    loop {
        for _ in 0..SPIN {
            if s.published.load(Ordering::Acquire) != seen {
                break;
            }
            std::hint::spin_loop();
        }
        let mut st = lock(&s.state);
        while st.generation == seen && !st.stop {
            s.sleeping.fetch_add(1, Ordering::SeqCst);
            st = s.wake.wait(st).unwrap_or_else(|e| e.into_inner());
            s.sleeping.fetch_sub(1, Ordering::SeqCst);
        }
        if st.stop {
            return;
        }
        seen = st.generation;
        let Some(job) = st.job.as_ref() else { continue };
        let (f, tasks) = (job.f, job.tasks);
        st.busy += 1;
        s.active.fetch_add(1, Ordering::AcqRel);
        drop(st);
        // SAFETY: the submitter keeps the closure alive while `busy > 0`
        claim(s, unsafe { &*f }, tasks);
        let mut st = lock(&s.state);
        st.busy -= 1;
        s.active.fetch_sub(1, Ordering::AcqRel);
        // the submitter sets its flag under the lock before sleeping, so with the lock held
        // here it is either asleep (flag set) or will see busy = 0 before it would sleep
        if st.busy == 0 && s.submitter_sleeps.load(Ordering::SeqCst) != 0 {
            s.done.notify_all();
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        lock(&self.shared.state).stop = true;
        self.shared.wake.notify_all();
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
