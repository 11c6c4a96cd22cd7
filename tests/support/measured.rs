//! Runs a command the way the hostile-input tests judge it: its exit code, its standard error,
//! its peak resident memory and its wall time, killed at a deadline (so a hang fails the test
//! instead of stalling it). Shared by the CLI crates' tests through `#[path]`.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

pub struct Outcome {
    /// The exit code (`None`: killed by a signal, or by the deadline).
    pub code: Option<i32>,
    pub stderr: String,
    /// The child's peak resident set, MB (`getrusage`'s `ru_maxrss`, from `wait4`).
    pub peak_mb: f64,
    pub seconds: f64,
    pub timed_out: bool,
}

pub fn run(cmd: &mut Command, deadline: Duration) -> Outcome {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let err_path = std::env::temp_dir().join(format!(
        "mofusion-measured-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let err_file = std::fs::File::create(&err_path).unwrap();
    let started = Instant::now();
    let child = cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(err_file).spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid value for wait4 to overwrite
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let mut timed_out = false;
    loop {
        // SAFETY: pid is our child; status and usage are valid for writes
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if r == pid {
            break;
        }
        assert_eq!(r, 0, "wait4 failed");
        if started.elapsed() > deadline && !timed_out {
            timed_out = true;
            // SAFETY: signalling our own child
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // the child is reaped here, so std's handle must not wait for it again
    std::mem::forget(child);
    let seconds = started.elapsed().as_secs_f64();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_file(&err_path);
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    Outcome { code, stderr, peak_mb: usage.ru_maxrss as f64 / 1024.0, seconds, timed_out }
}

/// A clean refusal, as SECURITY.md's rules have it: exit 1 or 2, one line on standard error
/// containing `says`, at most 1 GB resident and 5 s, and no file at `out` (when given).
pub fn assert_refused(what: &str, o: &Outcome, says: &str, out: Option<&std::path::Path>) {
    assert!(!o.timed_out, "{what}: still running after {:.1} s", o.seconds);
    assert!(matches!(o.code, Some(1) | Some(2)), "{what}: exit {:?}, stderr {}", o.code, o.stderr);
    let lines: Vec<&str> = o.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: not one line: {}", o.stderr);
    assert!(o.stderr.contains(says), "{what}: {}", o.stderr);
    assert!(o.peak_mb <= 1024.0, "{what}: {:.0} MB resident", o.peak_mb);
    assert!(o.seconds <= 5.0, "{what}: {:.1} s", o.seconds);
    if let Some(p) = out {
        assert!(!p.exists(), "{what}: left {}", p.display());
    }
}
