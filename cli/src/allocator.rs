//! The C allocator's settings for tensor work.
//!
//! burn-flex allocates a fresh buffer for nearly every tensor operation and frees it soon
//! after. With glibc's defaults, freed memory at the top of the heap is returned to the kernel
//! (trimmed) once more of it is free than the trim threshold (128 KiB by default, raised with
//! the mmap threshold), and the next operation's buffer
//! page-faults it back in, zeroed: measured on these 2 cores (`bench model --presets paper-womd
//! --agents 32,128 --backends flex`, three interleaved rounds), 16 % of the 32-agent forward pass
//! and 29 % of the 128-agent one, nearly all of the process's system time. With `M_TOP_PAD` at
//! 1 GiB the heap grows by that much more each time it grows and keeps that much when trimmed,
//! so the same pages serve the next operations: the process holds up to 1 GiB more of memory
//! it has freed, which the kernel takes back when the process ends.
//!
//! `MALLOC_TOP_PAD_` in the environment wins (glibc reads it itself), so a user can set any
//! other value, `0` included for glibc's default. Nothing changes on other platforms or C
//! libraries.

/// Bytes of padding kept at the top of the heap ([`keep_freed_memory`]).
pub const TOP_PAD_BYTES: i32 = 1 << 30;

/// Sets glibc's `M_TOP_PAD` to [`TOP_PAD_BYTES`] unless `MALLOC_TOP_PAD_` is set; whether it was
/// set (false elsewhere than glibc on Linux). Call it before any thread starts.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if std::env::var_os("MALLOC_TOP_PAD_").is_some() {
            return false;
        }
        // SAFETY: `mallopt` only changes a parameter of the allocator; it is called from `main`
        // before any other thread exists, and glibc takes its own lock for it.
        unsafe { libc::mallopt(libc::M_TOP_PAD, TOP_PAD_BYTES) == 1 }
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
    fn glibc_takes_the_top_pad() {
        if std::env::var_os("MALLOC_TOP_PAD_").is_some() {
            assert!(!keep_freed_memory(), "the environment's value wins");
        } else {
            assert!(keep_freed_memory(), "glibc refused M_TOP_PAD = {TOP_PAD_BYTES}");
        }
    }
}
