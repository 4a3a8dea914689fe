//! What the benchmark binaries share: percentiles of a latency sample, a process's memory
//! figures, and the exit path.

use std::future::Future;
use std::process::ExitCode;

/// The value at quantile `q` (0..=1) of `sorted`, by nearest rank; NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len().saturating_sub(1)) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

/// `(n, p50, p99, max)` of a sample.
pub fn summary(mut v: Vec<f64>) -> (usize, f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (
        v.len(),
        quantile(&v, 0.5),
        quantile(&v, 0.99),
        quantile(&v, 1.0),
    )
}

/// kB, the `/proc/<pid>/status` field `field` (e.g. `"VmRSS"`, `"VmHWM"`); `None` when the
/// process is gone or the field is missing.
pub fn proc_status_kb(pid: u32, field: &str) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// Runs a benchmark's `main` body: exit 2 for bad arguments, 1 for a failed run.
pub async fn run<A, F, Fut>(name: &str, args: anyhow::Result<A>, body: F) -> ExitCode
where
    F: FnOnce(A) -> Fut,
    Fut: Future<Output = anyhow::Result<()>>,
{
    let args = match args {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{name}: {e}");
            return ExitCode::from(2);
        }
    };
    match body(args).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e:#}");
            ExitCode::from(1)
        }
    }
}
