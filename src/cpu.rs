//! Process-wide settings for CPU runs, chosen by measurement on this project's machines
//! (README, Performance): the allocator keeps freed pages, and flex gets a fixed thread pool.
//! Binaries call [`configure`] once, first thing; they also install mimalloc as the global
//! allocator (`#[global_allocator]`, which a library must not impose on its users).
//! [`on_busy_pool`] keeps a run's threads awake between its parallel parts.

// mimalloc's C API, declared here: the Rust binding (libmimalloc-sys, `extended`) has no
// constant for `mi_option_purge_delay` in the mimalloc v3 it builds. By default mimalloc
// hands freed pages back to the OS after a few milliseconds, and every network op then faults
// in and zeroes fresh (huge) pages: ~1,500 faults and ~8% of a map 2 iteration, measured
// with `perf stat`.
unsafe extern "C" {
    fn mi_option_set(option: std::ffi::c_int, value: std::ffi::c_long);
}
/// `mi_option_purge_delay` in mimalloc v3's `mi_option_e`; -1 keeps freed pages.
const MI_OPTION_PURGE_DELAY: std::ffi::c_int = 15;

/// Sets the allocator's purging off and the size of the global rayon pool: the threads a
/// run's networks share (and flex's own ops). Fails if the pool was already built.
pub fn configure(threads: usize) -> Result<(), String> {
    // SAFETY: a plain option setter of the linked allocator, called before any thread starts.
    unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build_global()
        .map_err(|e| format!("--threads: {e}"))
}

/// Runs `f` compiled for AVX-512F where the CPU has it, for the baseline x86-64 otherwise:
/// the crate is built portable, and TF1 RMSProp's loop over map 2's 14 networks takes
/// 1.07 ms with AVX-512 against 1.4 ms without. What `f` calls must be `#[inline(always)]`
/// to be compiled with the feature. IEEE arithmetic either way: the same operations give
/// the same bits.
#[inline(always)]
pub fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        #[target_feature(enable = "avx512f")]
        fn run<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        // SAFETY: the CPU has AVX-512F, checked just above.
        return unsafe { run(f) };
    }
    f()
}

/// Runs `f` on a thread of the current rayon pool while the pool's other threads wait for
/// work by polling (`rayon::yield_now`) instead of sleeping, until `f` returns.
///
/// An iteration alternates short parallel parts with short serial ones (rollouts, returns,
/// batches). A rayon worker that finds no work goes to sleep within microseconds, and on
/// this project's virtual machines one woken at the start of the next part began its first
/// network 0.6-0.8 ms late (traced, map 2 `z` E = 24, 2 threads): about 0.3 ms of an 8 ms
/// iteration. Polling workers take the work at once; they burn their cores while `f`'s
/// serial parts run, which are the cores `f` was given.
///
/// `f` and the pollers are one broadcast job per thread, so no thread polls above `f`'s own
/// frames (which would wait for itself). Other work on the pool is run by the pollers too,
/// and holds `on_busy_pool` until it is done: give a run a pool of its own.
pub fn on_busy_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};
    /// Tells the pollers to stop when `f` is done, however it ends (a panic included, or
    /// they would poll forever).
    struct Done<'a>(&'a AtomicBool);
    impl Drop for Done<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
        }
    }
    let (body, done, result) = (Mutex::new(Some(f)), AtomicBool::new(false), Mutex::new(None));
    rayon::broadcast(|_| {
        // The first thread to get here runs `f`; the others poll until it is done.
        let claimed = body.lock().expect("no panic while held").take();
        match claimed {
            Some(f) => {
                let _done = Done(&done);
                let r = f();
                *result.lock().expect("no panic while held") = Some(r);
            }
            None => {
                while !done.load(Ordering::Acquire) {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::hint::spin_loop();
                    }
                }
            }
        }
    });
    result
        .into_inner()
        .expect("no panic while held")
        .expect("one thread ran f")
}
