//! Large zeroed f32 buffers for the basis.
//!
//! The basis is the one large allocation of a fit (up to gigabytes). It is an anonymous mapping, rounded up to whole 2
//! MB huge pages and advised `MADV_HUGEPAGE` (so that it gets transparent huge pages where they are on only on request,
//! as on Debian), and all of it is backed up front (`MADV_POPULATE_WRITE`, Linux 5.14+, each rayon thread populating
//! one part) before the basis loop writes it. Where huge pages are off, it is made of 4 KiB pages; where populating is
//! unsupported, the pages fault in as they are written; where mapping fails, the buffer is a `Vec`.
//!
//! Why populate: faulting the pages in from inside the basis loop interrupts its kernels, and each fault zeroes its
//! page through the caches the loop is working in. With huge pages in both arms (16 Dec 2026, alternating in one
//! session through the internal switch `TT_BASIS_NO_POPULATE`), populating gave a median basis stage of 0.144 s against
//! 0.194 s (`perf_probe fitrep`, 196608 × 21 × 37 at 11 × 37, 18 fits each).
//!
//! Why huge pages: one fault zeroes 2 MB instead of 4 KiB, and the kernel's cost per fault (memory-cgroup charging,
//! page-table locks, LRU insertion; about 1.2–1.8 µs per 4 KiB page on the development VM) is paid 512 times less
//! often. Backing the 320 MB basis of a 196608 × 21 × 37 fit at 11 × 37 took 0.015–0.021 s with huge pages against
//! 0.07–0.09 s with 4 KiB pages (`TT_REPS=6 perf_probe touch 320 0`, 16 Dec 2026, 8th session), and, alternating in one
//! session through the internal switch `TT_BASIS_PAGES=4k`:
//!
//! - `cargo bench --bench core -- "^fit/(gram_pass|paper_11x37)"`, three runs each, 11:11–11:17: `fit/paper_11x37`
//!   240.3, 250.5 and 245.6 ms against 292.1, 300.9 and 293.9 ms, so a fit ratio (against the adjacent Gram pass) of
//!   1.536×, 1.529× and 1.531× against 1.865×, 1.872× and 1.823×;
//! - the basis stage alone (`TT_AB=TT_BASIS_PAGES=4k TT_REPS=16 perf_probe basis`, in one process): medians 0.175 s
//!   against 0.226 s;
//! - one cold fit per process (`perf_probe fit 196608 21 37 11 37`, three each, alternating): basis stage 0.316–0.334 s
//!   against 0.290–0.319 s, the same within the noise; at Bonn size (`perf_probe fit 196608 81 81 27 61`, two each)
//!   2.06 and 2.11 s against 2.25 and 2.34 s.
//!
//! The slow case is virtual machines that report freed memory back to their host (virtio-balloon free page reporting,
//! which the development VM does for free 2 MB blocks a few seconds after they are freed): a huge page on such a block
//! must be backed again by the host when it is first written, about ten times as slowly. `perf_probe touch 320 3000` (a
//! 3 s pause before each mapping) took 0.19–0.20 s with huge pages against 0.08 s with 4 KiB pages, and the first fits
//! of a new process, whose memory the host took back long before, are slow with either (0.3–0.45 s for the 320 MB). A
//! scheme that populated huge pages in timed steps and switched to 4 KiB pages after a slow one was tried and dropped:
//! the 4 KiB pages that followed came from the same cold memory, and the fit bench gave 1.75×, 1.66× and 1.63× in the
//! runs above.
//!
//! The same A/B earlier the same day had favoured 4 KiB pages slightly (`fit/paper_11x37` 245.6, 255.3 and 253.3 ms
//! against 257.9, 261.9 and 258.7 ms), and the basis was made of them until then. The host's 4 KiB faults were faster
//! that morning (0.05–0.06 s per 320 MB).
//!
//! The buffer is not cached across fits: a one-fit process (`tt fit`) could not gain from it, and a library should not
//! hold hundreds of megabytes after its model is dropped.

use memmap2::MmapMut;

/// A zero-initialised, page-aligned `[f32]` of fixed length.
pub(crate) enum LargeF32 {
    /// An anonymous mapping (page-aligned, so f32-aligned).
    Mapped { map: MmapMut, len: usize },
    /// The fallback.
    Heap(Vec<f32>),
}

impl LargeF32 {
    /// `len` zeros.
    pub fn zeroed(len: usize) -> Self {
        let bytes = len.saturating_mul(4);
        if bytes >= HUGE {
            // Whole huge pages, so that the kernel aligns the mapping to them (the tail past `len` is never touched).
            if let Some(map) = bytes.checked_next_multiple_of(HUGE).and_then(|m| MmapMut::map_anon(m).ok()) {
                // `TT_BASIS_PAGES=4k` and `TT_BASIS_NO_POPULATE` are internal knobs for A/B probes, not an interface.
                #[cfg(target_os = "linux")]
                {
                    let small = std::env::var("TT_BASIS_PAGES").is_ok_and(|p| p == "4k");
                    let _ = map.advise(if small { memmap2::Advice::NoHugePage } else { memmap2::Advice::HugePage });
                    if std::env::var_os("TT_BASIS_NO_POPULATE").is_none() {
                        populate(&map, bytes);
                    }
                }
                return LargeF32::Mapped { map, len };
            }
        }
        LargeF32::Heap(vec![0.0; len])
    }

    /// The values, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        match self {
            // SAFETY: the mapping holds `len * 4` bytes, is page-aligned (so aligned for f32), zero-initialised by
            // the kernel (a valid f32 bit pattern), and borrowed mutably through `self`.
            LargeF32::Mapped { map, len } => unsafe {
                std::slice::from_raw_parts_mut(map.as_mut_ptr().cast::<f32>(), *len)
            },
            LargeF32::Heap(v) => v,
        }
    }
}

/// One transparent huge page (x86-64, and aarch64 with 4 KiB base pages).
const HUGE: usize = 1 << 21;

/// Backs the first `bytes` of `map` now, the current rayon pool's threads each populating a part (a multiple of
/// 2 MB). An error (a kernel older than 5.14, or memory pressure) only leaves the remaining pages to fault in when
/// written.
#[cfg(target_os = "linux")]
fn populate(map: &MmapMut, bytes: usize) {
    let threads = rayon::current_num_threads().max(1);
    let part = bytes.div_ceil(threads).div_ceil(HUGE) * HUGE;
    rayon::scope(|s| {
        for off in (0..bytes).step_by(part.max(1)) {
            s.spawn(move |_| {
                let _ = map.advise_range(memmap2::Advice::PopulateWrite, off, part.min(bytes - off));
            });
        }
    });
}

impl AsRef<[f32]> for LargeF32 {
    fn as_ref(&self) -> &[f32] {
        match self {
            // SAFETY: as in `as_mut_slice`, for a shared borrow.
            LargeF32::Mapped { map, len } => unsafe { std::slice::from_raw_parts(map.as_ptr().cast::<f32>(), *len) },
            LargeF32::Heap(v) => v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_buffers_are_writable_and_readable() {
        for len in [0usize, 10, 3 << 20] {
            let mut b = LargeF32::zeroed(len);
            assert!(b.as_ref().iter().all(|&x| x == 0.0));
            if len > 0 {
                b.as_mut_slice()[len - 1] = 2.5;
                assert_eq!(b.as_ref()[len - 1], 2.5);
            }
            assert_eq!(b.as_ref().len(), len);
        }
    }
}
