//! The threads a query's parallel parts run on.
//!
//! A search's parallel parts (the far queries' cell scan, the exact scores,
//! the exhaustive scan) run on rayon's threads. Called from a thread that
//! is not one of them, each part is handed to the pool and the calling
//! thread sleeps until it is done: the part waits for a sleeping worker to
//! wake, and the caller for its own wake at the end. Where waking an idle
//! core is slow, as on the virtual machine this was measured on (the
//! second worker 0.8-1.3 ms late in about half the far queries), that wait
//! is a large share of a query of a few milliseconds.
//!
//! [`work_on_calling_thread`] makes the calling thread worker 0 of a pool
//! of its own, so that the rayon work it starts (queries, scans, the index
//! build) begins at once on it, the other workers taking pieces as they
//! wake. `posedb` calls it for the commands that search, scan or build the
//! index, the evaluation first thing, and the Python package before each
//! search, ingest or removal.
//! Threads that never call it (ingest's file workers among them) keep
//! using rayon's global pool, as before.

use std::sync::OnceLock;

/// Makes the calling thread worker 0 of a new pool of rayon's default size
/// (`RAYON_NUM_THREADS`, else the logical CPUs), for the rest of the
/// process: every parallel part this thread starts runs on that pool, the
/// thread taking part instead of waiting. The pool is never dropped (rayon
/// cannot yet release a thread from a pool it joined), so it is for a
/// thread that runs as long as the process: a program's main thread, or
/// one thread that answers queries.
///
/// Returns whether the thread joined a pool now: `false` when it already
/// was a worker of one (this pool or another), or when another thread
/// called this first (one such pool per process).
pub fn work_on_calling_thread() -> Result<bool, rayon::ThreadPoolBuildError> {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    if rayon::current_thread_index().is_some() || POOL.get().is_some() {
        return Ok(false);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("posedb-worker-{i}"))
        .use_current_thread()
        .build()?;
    // A race with another thread: the loser's pool stays alive as well,
    // since its thread is now one of its workers.
    if let Err(pool) = POOL.set(pool) {
        std::mem::forget(pool);
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn the_calling_thread_becomes_worker_zero_and_does_part_of_the_work() {
        // Its own thread: joining a pool is for the thread's lifetime.
        std::thread::spawn(|| {
            assert_eq!(rayon::current_thread_index(), None);
            assert!(work_on_calling_thread().expect("a pool"));
            assert_eq!(rayon::current_thread_index(), Some(0));
            // A second call changes nothing.
            assert!(!work_on_calling_thread().expect("no error"));
            let me = std::thread::current().id();
            // The pool's size is rayon's default, as the global pool's.
            assert_eq!(
                rayon::current_num_threads(),
                rayon::ThreadPoolBuilder::new()
                    .build()
                    .expect("a pool")
                    .current_num_threads()
            );
            // The caller runs pieces itself (the first one at least: it
            // starts the work before any other worker can steal it).
            let by_caller: Vec<bool> = (0..64)
                .into_par_iter()
                .with_max_len(1)
                .map(|_| std::thread::current().id() == me)
                .collect();
            assert!(by_caller.iter().any(|&b| b), "{by_caller:?}");
            // The answers are those of the sequential loop.
            let sum: u64 = (0..100_000u64).into_par_iter().map(|x| x * x).sum();
            assert_eq!(sum, (0..100_000u64).map(|x| x * x).sum::<u64>());
        })
        .join()
        .expect("the test thread");
    }
}
