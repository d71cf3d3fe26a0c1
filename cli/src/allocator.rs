//! The C allocator's settings for tensor work.
//!
//! burn-flex allocates a fresh buffer for nearly every tensor operation and frees it soon
//! after. With glibc's defaults, buffers above the mmap threshold (128 KiB, raised as such
//! buffers are freed, up to 32 MiB) are mapped for each operation and unmapped after it, and
//! freed memory at the top of the heap is returned to the kernel once more of it is free than
//! the trim threshold: either way the next operation page-faults its buffer back in, zeroed.
//! Three settings keep the memory instead: the mmap threshold at its largest, 32 MiB (only
//! larger buffers are mapped), and the trim threshold and the top pad at 1 GiB (the heap grows
//! by 1 GiB more each time it grows and keeps that much when it shrinks). The top pad alone is
//! worse than nothing: setting it switches off glibc's raising of the mmap threshold, so every
//! buffer above 128 KiB is mapped again.
//!
//! Measured on these 2 cores (AMD EPYC, no AVX-512): see README, "The allocator". The process
//! holds up to about 1 GiB more of memory it has freed per arena, which the kernel takes back
//! when it ends.
//!
//! Any of `MALLOC_MMAP_THRESHOLD_`, `MALLOC_TRIM_THRESHOLD_`, `MALLOC_TOP_PAD_` in the
//! environment leaves all three to glibc and the environment. Nothing changes on other
//! platforms or C libraries.

/// The mmap threshold: glibc's largest (`HEAP_MAX_SIZE / 2` on 64-bit).
pub const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
/// The trim threshold and the top pad.
pub const KEPT_BYTES: i32 = 1 << 30;

/// The environment variables that leave the allocator to glibc.
pub const ENVIRONMENT: [&str; 3] = ["MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_"];

/// Sets glibc's mmap threshold, trim threshold and top pad (module docs) unless the environment
/// sets any; whether all three were set (false elsewhere than glibc on Linux). Call it before
/// any thread starts.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if ENVIRONMENT.iter().any(|v| std::env::var_os(v).is_some()) {
            return false;
        }
        let settings = [
            (libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
            (libc::M_TRIM_THRESHOLD, KEPT_BYTES),
            (libc::M_TOP_PAD, KEPT_BYTES),
        ];
        // SAFETY: `mallopt` only changes parameters of the allocator; it is called from `main`
        // before any other thread exists, and glibc takes its own lock for it.
        settings.iter().all(|&(parameter, value)| unsafe { libc::mallopt(parameter, value) } == 1)
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_the_three_settings() {
        if ENVIRONMENT.iter().any(|v| std::env::var_os(v).is_some()) {
            assert!(!keep_freed_memory(), "the environment's values win");
        } else {
            assert!(keep_freed_memory(), "glibc refused one of the settings");
        }
    }
}
