//! Fresh memory: mapping it ahead of its first writes, one system call for many pages
//! ([`populate`]), and joining pieces into one fresh array in parallel ([`par_concat`]). At
//! the bottom of the crate's imports: the neighbour search and the sparse matrices use it.
//!
//! Mapping:
//!
//! A fresh allocation is mapped lazily: the first write to every 4 KiB page traps into the
//! kernel, which zeroes the page (on a virtual machine the host may first have to back it).
//! Linux's `MADV_POPULATE_WRITE` (kernel 5.14 and later) maps a whole range in one call.
//! Measured on the AMD machine of run T in docs/performance.md (`bench/fresh_pages.c` and a
//! variant, 1 GiB, 2 threads, medians of 5): 0.38–0.44 s by first writes against 0.24–0.28 s
//! populated in pieces of 64 KiB to 2 MiB. Contents are unchanged (fresh memory stays zero);
//! where the call is not available it fails and the pages are mapped by the first writes as
//! before.
//!
//! One of the three places in the library with `unsafe` (a measured hot path; the others
//! are the neighbour scan and `linalg/prefetch.rs`): `madvise` takes a raw pointer.
#![allow(unsafe_code)]

use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

static CHECK_MEMORY: AtomicBool = AtomicBool::new(true);
/// The limit of [`set_memory_limit`] in bytes; 0 for none.
static MEMORY_LIMIT: AtomicU64 = AtomicU64::new(0);

/// Turns the check of a run's estimated memory against the machine's off (`anisph
/// --no-memory-check`) or on (the default).
pub fn set_memory_check(on: bool) {
    CHECK_MEMORY.store(on, Ordering::Relaxed);
}

/// Caps the memory the checks count as available at `bytes` (`anisph --memory GB`: a job's
/// share of a node, or a test of the checks), or lifts the cap (`None`, the default).
pub fn set_memory_limit(bytes: Option<u64>) {
    MEMORY_LIMIT.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// The memory the system can give a new process without swapping (`MemAvailable` of
/// `/proc/meminfo`), capped by [`set_memory_limit`], if it can be known and the check is on.
pub(crate) fn available_bytes() -> Option<u64> {
    if !CHECK_MEMORY.load(Ordering::Relaxed) {
        return None;
    }
    let limit = Some(MEMORY_LIMIT.load(Ordering::Relaxed)).filter(|&l| l > 0);
    let system = system_available_bytes();
    match (system, limit) {
        (Some(s), Some(l)) => Some(s.min(l)),
        (s, l) => s.or(l),
    }
}

/// The bytes available ([`available_bytes`]) where `needed` exceeds them: the one test of the
/// run's and a sparse LU's memory checks.
pub(crate) fn short_of(needed: f64) -> Option<u64> {
    available_bytes().filter(|&available| needed > available as f64)
}

/// `bytes` for a message: `3.2 GB`, or `41 MB` below 1 GB.
pub(crate) fn describe_bytes(bytes: f64) -> String {
    if bytes >= 1e9 {
        format!("{:.1} GB", bytes / 1e9)
    } else {
        format!("{:.0} MB", (bytes / 1e6).max(1.0))
    }
}

fn system_available_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Maps the whole pages inside `s` writable, as a write to each would (Linux; elsewhere, or
/// on a kernel without `MADV_POPULATE_WRITE`, nothing happens). Call it on memory about to be
/// written for the first time, in pieces of at least 64 KiB.
pub(crate) fn populate<T>(s: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        const PAGE: usize = 4096;
        let start = s.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(s);
        let (lo, hi) = (start.next_multiple_of(PAGE), end / PAGE * PAGE);
        if hi > lo {
            // SAFETY: [lo, hi) lies inside `s`, memory this process owns and may write (the
            // `&mut`); MADV_POPULATE_WRITE maps it as if written and changes no byte of it.
            // The result is ignored on purpose: on failure the first writes map the pages.
            let _ = unsafe {
                libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_POPULATE_WRITE)
            };
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = s;
}

/// The pieces joined in order, copied in parallel into a zeroed allocation (mapped lazily, so
/// its pages are first touched by the copying threads, not by one).
pub(crate) fn par_concat<T: Copy + Default + Send + Sync>(pieces: &[&[T]]) -> Vec<T> {
    let mut out = vec![T::default(); pieces.iter().map(|p| p.len()).sum()];
    let mut targets = Vec::with_capacity(pieces.len());
    let mut rest = out.as_mut_slice();
    for p in pieces {
        let (head, tail) = rest.split_at_mut(p.len());
        targets.push(head);
        rest = tail;
    }
    targets
        .into_par_iter()
        .zip(pieces)
        .for_each(|(dst, src)| dst.copy_from_slice(src));
    out
}

#[cfg(test)]
mod tests {
    use super::populate;

    /// Mapping changes no value: fresh zeros stay zero, written data stays, in whole slices,
    /// unaligned sub-slices and slices shorter than a page.
    #[test]
    fn populate_keeps_contents() {
        let n = 3 << 20;
        let mut fresh = vec![0.0f64; n];
        populate(&mut fresh[..]);
        assert!(fresh.iter().all(|&x| x == 0.0));
        let mut data: Vec<u32> = (0..n as u32).map(|i| i.wrapping_mul(2654435761)).collect();
        let expect = data.clone();
        populate(&mut data[..]);
        populate(&mut data[1..n - 3]);
        populate(&mut data[5..700]);
        populate(&mut data[7..7]);
        assert_eq!(data, expect);
        // and the mapped memory takes writes
        fresh[n - 1] = 1.0;
        assert_eq!(fresh.iter().sum::<f64>(), 1.0);
    }
}
