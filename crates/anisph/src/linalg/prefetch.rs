//! Software prefetch for the loops that stream a CSR matrix (SpMV, Gauss–Seidel).
//!
//! The hardware prefetchers follow the value and column arrays, but not far enough ahead to
//! keep one core's memory requests in flight: on the bench's 2D 10⁶ full-scheme matrix
//! (68 M non-zeros), SpMV on 2 threads went from about 18 GB/s to about 24 GB/s when each row
//! first asks for the entries [`AHEAD`] places further on (CHANGELOG). Prefetching changes
//! no result: the arithmetic is untouched.
//!
//! One of the three places in the library with `unsafe` (a measured hot path; the others
//! are the neighbour scan and `populate.rs`): `_mm_prefetch` takes a raw pointer. On targets
//! other than x86-64 the hint is a no-op.
#![allow(unsafe_code)]

/// How many entries ahead of the current row a streaming loop asks for: 4 KiB of values and
/// 2 KiB of column indices. 256 to 1024 measured alike; 512 was the best of them by a little.
pub(crate) const AHEAD: usize = 512;

/// Hints the CPU to load the cache lines that hold `s[from..to]` (clipped to `s`), one hint per
/// 64 bytes.
#[inline(always)]
pub(crate) fn prefetch<T>(s: &[T], from: usize, to: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let step = (64 / std::mem::size_of::<T>()).max(1);
        let to = to.min(s.len());
        let mut p = from;
        while p < to {
            // SAFETY: `p < s.len()`, so the pointer is inside `s`; a prefetch loads nothing
            // into registers and cannot fault.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(s.as_ptr().add(p).cast::<i8>()) };
            p += step;
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (s, from, to);
}
