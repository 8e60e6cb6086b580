//! Process-wide settings for CPU runs, chosen by measurement on this project's machines
//! (README, Performance): the allocator keeps freed pages, and flex gets a fixed thread pool.
//! Binaries call [`configure`] once, first thing; they also install mimalloc as the global
//! allocator (`#[global_allocator]`, which a library must not impose on its users).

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
