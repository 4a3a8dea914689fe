//! A fixed pool of worker threads over a list of jobs, shared by the campaigns: results come
//! back in job order whatever the thread count, the first failure stops the hand-out, and a
//! panicking worker is an error rather than a crash of the campaign.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Why [`run_all`] did not complete.
#[derive(Debug)]
pub enum PoolError<E> {
    /// A job failed (the first in job order among those that ran).
    Job(E),
    /// A worker panicked, or a job was never run.
    Worker,
}

/// Runs `work` on every job on `threads` threads (at least one, at most one per job), and
/// `finished(done, &result)` once per job that succeeded, one call at a time, `done` counting
/// them from 1. The results, in job order.
pub fn run_all<J, T, E>(
    jobs: &[J],
    threads: usize,
    work: impl Fn(&J) -> Result<T, E> + Sync,
    finished: impl Fn(usize, &T) + Sync,
) -> Result<Vec<T>, PoolError<E>>
where
    J: Sync,
    T: Send,
    E: Send,
{
    let total = jobs.len();
    let next = AtomicUsize::new(0);
    let done = Mutex::new(0usize);
    let slots: Mutex<Vec<Option<Result<T, E>>>> = Mutex::new((0..total).map(|_| None).collect());
    let worker = || loop {
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(job) = jobs.get(i) else { break };
        let r = work(job);
        if let Ok(t) = &r {
            if let Ok(mut d) = done.lock() {
                *d += 1;
                finished(*d, t);
            }
        }
        let failed = r.is_err();
        if let Ok(mut s) = slots.lock() {
            s[i] = Some(r);
        }
        if failed {
            // Stop handing out work; the error is returned below.
            next.store(total, Ordering::SeqCst);
        }
    };
    let all_joined = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads.clamp(1, total.max(1)))
            .map(|_| scope.spawn(worker))
            .collect();
        handles.into_iter().all(|h| h.join().is_ok())
    });
    if !all_joined {
        return Err(PoolError::Worker);
    }
    let slots = slots.into_inner().map_err(|_| PoolError::Worker)?;
    let mut results = Vec::with_capacity(total);
    let mut missing = false;
    for slot in slots {
        match slot {
            Some(Ok(t)) => results.push(t),
            Some(Err(e)) => return Err(PoolError::Job(e)),
            None => missing = true,
        }
    }
    if missing {
        return Err(PoolError::Worker);
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_job_order_whatever_the_threads() {
        let jobs: Vec<u64> = (0..200).collect();
        for threads in [1, 2, 7, 500] {
            let seen = Mutex::new(Vec::new());
            let out = run_all(
                &jobs,
                threads,
                |j| Ok::<u64, ()>(j * j),
                |n, _| seen.lock().expect("lock").push(n),
            )
            .expect("no failure");
            assert_eq!(out, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
            let mut seen = seen.into_inner().expect("lock");
            seen.sort_unstable();
            assert_eq!(seen, (1..=200).collect::<Vec<usize>>(), "{threads} threads");
        }
    }

    #[test]
    fn the_first_failure_is_returned_and_stops_the_hand_out() {
        let jobs: Vec<u64> = (0..1000).collect();
        let ran = AtomicUsize::new(0);
        let r = run_all(
            &jobs,
            1,
            |&j| {
                ran.fetch_add(1, Ordering::SeqCst);
                if j == 10 {
                    Err(j)
                } else {
                    Ok(j)
                }
            },
            |_, _| {},
        );
        assert!(matches!(r, Err(PoolError::Job(10))), "{r:?}");
        assert_eq!(ran.load(Ordering::SeqCst), 11, "nothing after the failure");
    }

    #[test]
    fn a_panicking_job_is_a_worker_error() {
        let jobs = [1, 2, 3];
        let r = run_all(
            &jobs,
            2,
            |&j| {
                assert!(j != 2, "job 2 panics");
                Ok::<i32, ()>(j)
            },
            |_, _| {},
        );
        assert!(matches!(r, Err(PoolError::Worker)), "{r:?}");
    }

    #[test]
    fn no_jobs_give_no_results() {
        let jobs: [u8; 0] = [];
        let r = run_all(&jobs, 2, |&j| Ok::<u8, ()>(j), |_, _| {});
        assert_eq!(r.expect("empty"), Vec::<u8>::new());
    }
}
